"""Probes: scalar readings taken every step inside the scan (no host callbacks). Escaped
particles (State.escaped) are left out of every reading.

A probe is a name and a pure function `reading(state) -> scalar`, built by a factory that
closes over the scene's static data (the `SaveAt(fn=...)` pattern: statistics instead of full
states). The run loop returns one array per probe, on the same time axis as the diagnostics.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax.numpy as jnp
import numpy as np

from .kernels import weight
from .scene import FLUID, WALL, Scene


class Probe(NamedTuple):
    name: str
    reading: Callable  # state -> scalar
    unit: str = ""
    description: str = ""
    # an elevation probe's height (state -> m): `reading` is it less its reading at rest
    height: Callable | None = None

    def at_rest(self, state) -> "Probe":
        """This elevation probe with its zero on `state` (the scene at rest, e.g. a settled
        start): it then reads 0 there; any other probe as it is."""
        if self.height is None:
            return self
        zero = float(self.height(AtRest(state.position, state.escaped)))
        return self._replace(reading=lambda s, height=self.height: height(s) - zero)


class AtRest(NamedTuple):
    """A state at rest as far as an elevation probe reads it: positions and the escaped mask."""

    position: object
    escaped: object


def _horizontal(point, scene: Scene):
    point = np.atleast_1d(np.asarray(point, float))
    if point.shape != (scene.dimension - 1,):
        raise ValueError(f"probe position: {point.tolist()} must have {scene.dimension - 1} horizontal "
                         f"coordinate(s) in {scene.dimension}D")
    return point


def _elevation(name: str, height: Callable, scene: Scene, description: str) -> Probe:
    """An elevation probe: `height` above the scene's own still level, its reading on the scene
    as packed (whatever its lattice and dimension; `Probe.at_rest` moves the zero to a settled
    start); a scene without still water (a drop) reads the height itself."""
    if scene.still_level is None:
        return Probe(name, height, "m", description)
    packed = AtRest(jnp.asarray(scene.position), jnp.zeros(scene.n_particles, bool))
    return Probe(name, height, "m", description, height).at_rest(packed)


def wave_highest(name: str, scene: Scene, point, half_width: float | None = None) -> Probe:
    """Classic wave probe: the highest fluid particle whose horizontal distance to the probe line
    is below `half_width` (default l0), its top (half a spacing above its centre) read as
    elevation above the scene's still level (`_elevation`). Piecewise constant in time: jumps
    when the top particle changes; not differentiable."""
    x = jnp.asarray(_horizontal(point, scene))
    hw = scene.l0 if half_width is None else half_width
    fluid = jnp.asarray(scene.kind == FLUID)

    def top(state):
        r = state.position
        near = fluid & ~state.escaped & (jnp.sqrt(jnp.sum((r[:, :-1] - x) ** 2, axis=-1)) < hw)
        return jnp.max(jnp.where(near, r[:, -1], -jnp.inf)) + 0.5 * scene.l0

    return _elevation(name, top, scene, "highest-particle wave probe")


def wave_column(name: str, scene: Scene, point, width: float | None = None) -> Probe:
    """Smooth wave probe: the fluid column height under the probe from a horizontal Gaussian
    weighting of particle volumes, eta = l0^D sum_j K(x_j - x_p) / int K less its still level
    (`_elevation`). Differentiable;
    counts every fluid particle in the column, droplets included, and reads a smoothed surface
    (width default 2 l0)."""
    x = jnp.asarray(_horizontal(point, scene))
    s = 2.0 * scene.l0 if width is None else width
    fluid = jnp.asarray(scene.kind == FLUID)
    dh = scene.dimension - 1
    volume = scene.l0 ** scene.dimension
    norm = (2.0 * np.pi * s * s) ** (dh / 2.0)  # integral of the Gaussian over the horizontal

    def column(state):
        d2 = jnp.sum((state.position[:, :-1] - x) ** 2, axis=-1)
        k = jnp.where(fluid & ~state.escaped, jnp.exp(-0.5 * d2 / (s * s)), 0.0)
        return volume * jnp.sum(k) / norm

    return _elevation(name, column, scene, "column-height wave probe")


def wall_max_elevation(name: str, scene: Scene, axis: int = 0, side: str = "low", reach: float | None = None) -> Probe:
    """Highest fluid particle within `reach` (default 1.5 l0) of a side wall (axis, low|high side),
    as elevation above still water (the paper's Fig. 9)."""
    fluid_r = scene.position[scene.kind == FLUID]
    plane = fluid_r[:, axis].min() - 0.5 * scene.l0 if side == "low" else fluid_r[:, axis].max() + 0.5 * scene.l0
    reach = 1.5 * scene.l0 if reach is None else reach
    fluid = jnp.asarray(scene.kind == FLUID)

    def top(state):
        r = state.position
        near = fluid & ~state.escaped & (jnp.abs(r[:, axis] - plane) < reach)
        return jnp.max(jnp.where(near, r[:, -1], -jnp.inf)) + 0.5 * scene.l0

    return _elevation(name, top, scene, "maximum elevation at a wall")


def wall_pressure(name: str, scene: Scene, point, radius: float | None = None, density: float = 1000.0,
                  gravity: float = 9.81) -> Probe:
    """The pressure on a wall at `point`. Wall particles: the mean pressure of those within
    `radius` (default 1.5 l0). Walls as planes: the fluid's pressure extended hydrostatically to
    the point (as the walls' region holds it), p_j + rho g (z_j - z), averaged with the density
    kernel's weights over the fluid within its radius (2.1 l0) of the point; 0 where none is
    (a dry wall)."""
    point = np.asarray(point, float)
    if scene.planes is not None:
        re = 2.1 * scene.l0 if radius is None else radius
        target = jnp.asarray(point)
        fluid = jnp.asarray(scene.kind == FLUID)
        depth_scale = density * gravity

        def extended(state):
            r = jnp.sqrt(jnp.sum((state.position - target) ** 2, axis=-1))
            w = jnp.where(fluid & ~state.escaped, weight(r, re, "improved", jnp), 0.0)
            p = state.pressure + depth_scale * (state.position[:, -1] - target[-1])
            total = jnp.sum(w)
            return jnp.where(total > 0, jnp.sum(w * p) / jnp.where(total > 0, total, 1.0), 0.0)

        return Probe(name, extended, "Pa", "wall pressure (the fluid's, extended to the wall)")
    radius = 1.5 * scene.l0 if radius is None else radius
    sel = (scene.kind == WALL) & (np.linalg.norm(scene.position - point, axis=1) < radius)
    if not sel.any():
        raise ValueError(f"probe position: no wall particle within {radius} m of {point.tolist()}")
    idx = jnp.asarray(np.nonzero(sel)[0])

    def reading(state):
        return jnp.mean(state.pressure[idx])

    return Probe(name, reading, "Pa", "wall pressure")


def fluid_pressure(name: str, scene: Scene, point, radius: float | None = None) -> Probe:
    """Mean pressure of the fluid particles within `radius` (default 2 l0) of a fixed point, a
    set that changes as the fluid moves (0 when none is near). For the inside of a drop, or a
    point in the bulk of a tank."""
    point = jnp.asarray(np.asarray(point, float))
    radius = 2.0 * scene.l0 if radius is None else radius
    fluid = jnp.asarray(scene.kind == FLUID)

    def reading(state):
        near = fluid & ~state.escaped & (jnp.sum((state.position - point) ** 2, axis=-1) < radius**2)
        count = jnp.sum(near)
        return jnp.sum(jnp.where(near, state.pressure, 0.0)) / jnp.maximum(count, 1)

    return Probe(name, reading, "Pa", "fluid pressure near a point")
