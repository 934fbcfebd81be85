"""Walls as planes (jaxmps/walls.py): what the planes add to a row, checked against the lattice
they stand for, and runs on them (hydrostatic pressure, no particle through a wall, a dry wall).

Tolerances: the tables are float64 lattice sums read in float32 at their nodes, so the lattice
at rest gets its full neighbourhood to round-off (1e-5 asked, 2e-7 measured); the hydrostatic
wall pressure within 2% (the still-water benchmark's target), measured 0.1-0.7%.
"""
from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import analysis, casefile, cases, kernels, lattice, theory
from jaxmps import probes as pb
from jaxmps import scene as sc
from jaxmps import walls
from jaxmps.kernels import weight
from jaxmps.setup import build
from jaxmps.simulation import Simulation

L0 = 0.02


def _lattice_sums(position, re):
    r = np.linalg.norm(position[:, None] - position[None], axis=-1)
    w = weight(r, re, "improved") * (r > 0)
    off = position[None] - position[:, None]
    inv2 = w / np.where(r > 0, r**2, 1.0)
    return w.sum(1), (off * inv2[..., None]).sum(1), np.einsum("ija,ijb,ij->iab", off, off, inv2)


@pytest.mark.parametrize("dimension, packing", [(2, "square"), (3, "square"), (2, "hexagonal"), (3, "fcc")])
def test_full_neighbourhood_at_rest_next_to_walls_edges_and_corners(dimension, packing):
    """A closed box of each lattice at rest: every row, next to a wall, an edge or a corner, has
    the full lattice's number density n0 at both radii, a zero gradient sum and the identity as
    its corrective matrix, once the planes' part is added (a close packing's box is no whole
    number of pitches wide, so its two sides see the lattice at different phases)."""
    size = (8 * L0,) * dimension
    scene = sc.box(size, [((0.0,) * dimension, size)], L0, walls="planes", packing=packing)
    assert scene.n_particles == scene.n_fluid and scene.walls == "planes"
    if packing == "square":
        assert scene.n_fluid == 8**dimension
    tabs = walls.tables(scene.planes, L0, 2.1 * L0, 4.01 * L0, "improved")
    x = scene.position
    beyond = walls.wall_sums(np.asarray(x, np.float32), scene.planes, tabs)
    dref = kernels.reference_values(dimension, L0, 2.1 * L0, "improved", packing)
    lref = kernels.reference_values(dimension, L0, 4.01 * L0, "improved", packing)
    n, g, m = _lattice_sums(x, 2.1 * L0)
    nl, _, _ = _lattice_sums(x, 4.01 * L0)
    corner = np.all(np.minimum(x, np.asarray(size) - x) < 1.6 * L0, axis=1)
    assert corner.sum() >= 2**dimension  # the rows checked include the corners
    np.testing.assert_allclose((n + np.asarray(beyond.density)) / dref.n0, 1.0, atol=1e-5)
    np.testing.assert_allclose((nl + np.asarray(beyond.laplacian)) / lref.n0, 1.0, atol=1e-5)
    assert np.abs(g + np.asarray(beyond.gradient)).max() * L0 / dref.n0 < 1e-5
    moment = dimension / dref.n0 * (m + np.asarray(beyond.moment))
    np.testing.assert_allclose(moment, np.broadcast_to(np.eye(dimension), moment.shape), atol=1e-5)
    # without the planes a corner row misses more than half its neighbourhood
    assert (n / dref.n0)[corner].min() < 0.5


def test_an_open_top_has_no_plane():
    scene = sc.tank((10 * L0, 10 * L0), 4 * L0, L0, walls="planes", packing="square")
    assert scene.planes.hi == (10 * L0, None) and scene.n_particles == 40
    tabs = walls.tables(scene.planes, L0, 2.1 * L0, 4.01 * L0, "improved")
    beyond = walls.wall_sums(np.asarray(scene.position, np.float32), scene.planes, tabs)
    top = scene.position[:, 1] > 3 * L0
    mid = np.abs(scene.position[:, 0] - 5 * L0) < 2 * L0
    # the top row at mid-tank feels the floor only (4 l0 below is beyond the density radius)
    assert np.all(np.asarray(beyond.density)[top & mid] == 0.0)


def test_keep_inside_holds_particles_in_and_stops_their_outward_motion():
    planes = walls.Planes((0.0, 0.0), (1.0, None))
    x = np.array([[-0.01, 0.5], [0.5, -0.2], [1.2, 3.0], [0.5, 0.5]], np.float32)
    u = np.array([[-1.0, 0.3], [0.1, -2.0], [1.0, 1.0], [-1.0, -1.0]], np.float32)
    x2, u2 = (np.asarray(a) for a in walls.keep_inside(jnp.asarray(x), jnp.asarray(u), planes, 0.0))
    np.testing.assert_allclose(x2, [[0.0, 0.5], [0.5, 0.0], [1.0, 3.0], [0.5, 0.5]])
    np.testing.assert_allclose(u2, [[0.0, 0.3], [0.1, 0.0], [0.0, 1.0], [-1.0, -1.0]])


def test_walls_need_a_known_name_and_slip_needs_planes():
    with pytest.raises(ValueError, match="scene.walls: 'bricks' is not one of"):
        sc.tank((1.0, 0.4), 0.2, L0, walls="bricks")
    with pytest.raises(ValueError, match="scene.wall_velocity: 'slip' needs walls as planes"):
        cases.get("still-water-2d").override({"scene.walls": "particles", "scene.wall_velocity": "slip"})
    # 'auto' makes 2D walls particles: the same refusal, before any compile
    with pytest.raises(ValueError, match="scene.wall_velocity: 'slip' needs walls as planes; scene.walls = 'auto'"):
        cases.get("still-water-2d").override({"scene.wall_velocity": "slip"}).build_scene()


# 3D: still-water-3d's own test (tests/test_still_water.py), whose walls are planes by default
@pytest.mark.parametrize("packing", ["square", "hexagonal"])
def test_hydrostatic_wall_pressure_on_planes(packing, name="still-water-2d", l0=0.02, dt=0.002):
    """Still water on planes: the bottom's pressure, read at l0 / 2 below the floor as the wall
    particles' layer is, within 2% of rho g (h + l0 / 2), and no particle leaves the tank. The
    hexagonal packing on planes fills the tank's width (every lattice point inside it: 46.5
    pitches a layer on average for 46.5 in the tank) and stays as packed (largest speed under
    0.5% of sqrt(g h); measured 0.09% over 5 s in benchmarks/results/still_water.md)."""
    case = casefile.apply_sets(cases.get(name).at_resolution(l0), [
        'scene.walls="planes"', f'solver.method.packing="{packing}"', f"time.dt={dt}", "time.settle=1.0",
        "time.t_end=1.0"])
    setup = build(case)
    assert setup.model.terms["walls"] == "planes" and setup.scene.n_particles == setup.scene.n_fluid
    result = Simulation(setup).run(case.time.t_end)
    assert result.ok, result.message
    h = setup.scene.still_level
    bottom = np.asarray(result.probes["bottom-centre"])
    exact = case.fluid.density * 9.81 * (h + l0 / 2)
    assert abs(bottom[len(bottom) // 2:].mean() / exact - 1) < 0.02
    x = np.asarray(result.state.position)
    size = np.asarray(case.scene.tank)
    assert np.all(x >= 0) and np.all(x[:, :-1] <= size[:-1])
    if packing == "hexagonal":
        layers = np.unique(np.round(setup.scene.position[:, 1] / (0.1 * l0)))
        pitch = lattice.spacing(packing, l0)
        assert abs(setup.scene.n_fluid / len(layers) * pitch / size[0] - 1) < 0.5 * pitch / size[0]
        assert setup.scene.still_level == pytest.approx(len(layers) * lattice.layer(packing, l0), rel=1e-12)
        speed = np.linalg.norm(np.asarray(result.state.velocity), axis=1).max()
        assert speed < 0.005 * np.sqrt(9.81 * h)


@pytest.mark.parametrize("name, l0", [("dam-break-2d", 0.02), ("dam-break-3d", 0.05)])
def test_dam_break_on_planes_keeps_every_particle_in_the_box_and_the_far_wall_dry_until_the_surge(name, l0):
    """The dam break on planes (2D at l0 = 0.02 m on the square lattice; 3D, the column extruded
    across the box, at 0.05 m) to T = t sqrt(2 g / a) = 3.2: no fluid particle outside the box at
    any step (its extreme coordinates read every step), and the right wall's pressure 0 until the
    front is near it."""
    case = cases.get(name)
    case = casefile.apply_sets(case, ['scene.walls="planes"', 'solver.method.packing="square"', f"scene.l0={l0}",
                                      f"time.dt={2.5e-4 * l0 / 0.01}"])
    a = case.scene.blocks[0][1][0]
    nf = case.build_scene().n_fluid
    size = jnp.asarray(case.scene.tank)
    extra = [pb.Probe("lowest", lambda st: jnp.min(st.position[:nf])),
             pb.Probe("beyond", lambda st: jnp.max(st.position[:nf] - size)),
             pb.Probe("front", lambda st: jnp.max(st.position[:nf, 0]))]
    setup = build(case)
    result = Simulation(setup, probes=[*setup.probes, *extra]).run(3.2 / np.sqrt(2 * 9.81 / a))
    assert result.ok, result.message
    assert np.min(result.probes["lowest"]) >= 0.0 and np.max(result.probes["beyond"]) <= 0.0
    p, front = np.asarray(result.probes["right-wall-pressure"]), np.asarray(result.probes["front"])
    assert np.all(p[front < case.scene.tank[0] - 4.01 * l0] == 0.0)
    assert front.max() > 0.8 * case.scene.tank[0]  # the surge got that far


@pytest.mark.slow
def test_free_decay_3d_period_on_planes():
    """free-decay-3d (a 5 mm mode-(1,0) wave in the paper's 1 m x 1 m tank, l0 = 0.04 m, on its
    default walls, planes): the period from the least-squares sinusoid of the side column over
    three periods within 2% of linear theory (measured -0.98%; -3.22% on wall particles,
    benchmarks/results/walls_3d.md). About 2 minutes: `make test-slow`."""
    case = cases.get("free-decay-3d")
    w1 = theory.omega_n(1, case.scene.tank[0], case.scene.depth)
    setup = build(case)
    assert setup.scene.walls == "planes"
    result = Simulation(setup).run(3 * 2 * np.pi / w1)
    assert result.ok, result.message
    omega = analysis.fitted_frequency(result.time, result.probes["side-column"], w1)
    assert abs(w1 / omega - 1) < 0.02
