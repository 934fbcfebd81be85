"""Surface tension as a continuum surface force (section 1.8): F_s = sigma kappa grad C.

[choice, docs/method.md] The paper takes the curvature from the contoured CSF of Duan, Koshizuka &
Chen (2015); jaxmps uses a smoothed-colour CSF with a tangential-moment curvature, measured in
tests/test_surface_tension.py against discs and balls of known radius:

1. colour: C~_i = n_i / n0 at the Laplacian radius (4.01 l0), counting every particle
   (walls and ghosts too, so a wall is not an interface); non-fluid particles take C~ = 1;
2. its gradient g_i = D/n0 sum_j (C~_j - C~_i) r_ij / |r_ij|^2 W_ij, the inward normal
   m_i = g_i / |g_i| where |g_i| l0 > `band` (the interface band, 2-3 layers);
3. curvature kappa_i = -(D - 1) sum_j (m_j - m_i).r_ij W_ij / |r_ij|^2 / sum_j |r_ij,t|^2 W_ij / |r_ij|^2
   after two passes of kernel smoothing of m along the band (a particle staircase has flat runs
   whose corners carry all the turning), over band neighbours on the same side
   (m_j . m_i > 0), r_ij,t the part of r_ij tangent to
   the surface: m varies only along the surface, so normalising by the tangential second moment
   keeps the estimate unbiased in a band a few particles thick, where the MPS divergence's
   isotropic n0 / D would not be;
4. force per unit mass a_i = (sigma / rho) kappa_i m_i |g_i| / I0, where I0 = l0 sum |g| across a
   flat free surface of the ideal lattice, so the discrete delta function integrates to one
   across the interface (there are no air particles to carry the other half of the colour jump).

A convex surface is pushed inwards, and the pressure equation turns that into the Laplace
pressure sigma kappa inside. sigma is a traced `Physics` value; a scene with sigma = 0 compiles
none of this.
"""
from __future__ import annotations

import itertools
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from . import operators as ops
from .kernels import weight
from .walls import wall_sums


class SurfaceTensionReference(NamedTuple):
    band: float  # |grad C~| l0 above which a particle belongs to the interface band
    delta_norm: float  # I0: l0 * sum of |grad C~| down a column through a flat free surface


def flat_surface_reference(dimension: int, l0: float, re: float, kernel: str, n0: float) -> SurfaceTensionReference:
    """I0 from a half-filled ideal lattice (the column through its centre), like |F|0."""
    m = int(np.ceil(re / l0)) + 2
    depth = 3 * m
    horizontal = [range(-m, m + 1)] * (dimension - 1)
    cells = np.array(list(itertools.product(*horizontal, range(-depth, 1))), float) * l0
    r = np.linalg.norm(cells[:, None, :] - cells[None, :, :], axis=-1)
    w = weight(r, re, kernel) * (r > 0)
    colour = w.sum(1) / n0
    # the deepest rows miss neighbours below (the block ends there): treat them as bulk
    colour[cells[:, -1] < -(depth - m) * l0] = 1.0
    offset = cells[None, :, :] - cells[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        g = dimension / n0 * np.nansum(((colour[None, :] - colour[:, None]) * w / np.where(r > 0, r**2, 1))[..., None]
                                       * offset, axis=1)
    column = np.all(np.abs(cells[:, :-1]) < 1e-9, axis=1) & (cells[:, -1] >= -(depth - m) * l0)
    norm = np.linalg.norm(g[column], axis=1)
    return SurfaceTensionReference(band=0.05, delta_norm=float(l0 * norm.sum()))


def make_force(scene, solver, laplacian_ref, wall_tables=None):
    """The surface-tension acceleration for the `Model.forces` slot. With walls as planes
    (`wall_tables`), their number density completes the colour, so a wall is not an interface."""
    D, l0, nf = scene.dimension, scene.l0, scene.n_fluid
    n0 = laplacian_ref.n0
    ref = flat_surface_reference(D, l0, solver.operators.re_laplacian * l0, solver.operators.kernel, n0)

    def force(position, velocity, pairs, surface, physics, model):
        beyond = None
        if wall_tables is not None:
            beyond = wall_sums(position[:nf], scene.planes, wall_tables).laplacian
        a, _ = acceleration_and_curvature(pairs, nf, D, l0, n0, ref, physics.surface_tension / physics.density,
                                          beyond=beyond)
        return a

    return force


def acceleration_and_curvature(pairs, n_fluid, dimension, l0, n0, ref, sigma_over_rho, smoothing_passes: int = 2,
                               beyond=None):
    """(acceleration (nf, D), curvature (nf,) with 0 outside the band) from fluid-row pairs;
    `beyond` (nf,): number density the pairs do not hold (walls as planes)."""
    D = dimension
    w = pairs.w_laplacian
    n_lap = ops.number_density(w)
    if beyond is not None:
        n_lap = n_lap + beyond
    colour = n_lap / n0
    j_fluid = pairs.index < n_fluid
    jj = jnp.minimum(pairs.index, n_fluid - 1)
    cj = jnp.where(j_fluid, colour[jj], 1.0)
    inv_r2 = w / pairs.distance2
    g = D / n0 * jnp.sum(((cj - colour[:, None]) * inv_r2)[..., None] * pairs.offset, axis=1)
    g_norm = jnp.sqrt(jnp.sum(g**2, axis=-1) + (1e-12 / l0) ** 2)
    band = g_norm * l0 > ref.band
    m = jnp.where(band[:, None], g / g_norm[:, None], 0.0)
    for _ in range(smoothing_passes):
        # smooth the normals along the band: a particle staircase has flat runs of several l0
        # whose corners carry all the turning, which a 4 l0 stencil sees as zero curvature
        # between spikes; two passes of kernel averaging spread it (tests/test_surface_tension.py
        # reads the curvature of discs against 1/R)
        mj = m[jj]
        same = j_fluid & band[jj] & (jnp.sum(mj * m[:, None, :], axis=-1) > 0.0)
        ms = m + jnp.sum(jnp.where(same, w, 0.0)[..., None] * mj, axis=1) / jnp.maximum(jnp.max(w), 1e-30)
        m = jnp.where(band[:, None], ms / jnp.sqrt(jnp.sum(ms**2, -1, keepdims=True) + 1e-30), 0.0)
    mj = m[jj]
    use = j_fluid & band[jj] & (jnp.sum(mj * m[:, None, :], axis=-1) > 0.0) & (w > 0)
    dm_dot_r = jnp.sum((mj - m[:, None, :]) * pairs.offset, axis=-1)
    r_normal = jnp.sum(pairs.offset * m[:, None, :], axis=-1)
    r_t2 = jnp.maximum(pairs.distance2 - r_normal**2, 0.0)
    num = jnp.sum(jnp.where(use, dm_dot_r * inv_r2, 0.0), axis=1)
    den = jnp.sum(jnp.where(use, r_t2 * inv_r2, 0.0), axis=1)
    kappa = jnp.where(band & (den > 0), -(D - 1) * num / jnp.where(den > 0, den, 1.0), 0.0)
    delta = g_norm / ref.delta_norm
    acc = (sigma_over_rho * kappa * delta)[:, None] * m
    return jnp.where(band[:, None], acc, 0.0), kappa
