"""Dry walls read the atmosphere: a wall row with no fluid particle within the Laplacian radius
is held at p = 0 (not solved for), the pressure system stays symmetric positive definite, and
what the state carries (probes, frames) is the pressure the step applies, never suction where no
fluid touches. The dam break's right-wall probe is the user's case: 0 exactly until the front
comes within reach of the probe's wall particles, then the impact."""
import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import cases, operators as ops, pressure as ppe, probes as pb
from jaxmps.config import Solver
from jaxmps.neighbors import builder_for
from jaxmps.scene import WALL
from jaxmps.simulation import Simulation
from jaxmps.step import make_model


def test_held_rows_are_dirichlet_rows_of_an_spd_system(rng):
    """Held rows against the dense reference: the same system with those unknowns eliminated at
    p = 0 (their columns dropped, their couplings onto the wet neighbours' diagonals)."""
    c = cases.get("dam-break-2d").at_resolution(0.04)
    s = c.build_scene()
    m = make_model(s, c.fluid, Solver().replace(precision="float64"), c.time.dt)
    R = jnp.asarray(s.position, jnp.float64)
    nb = builder_for(s, m.solver).allocate(R)
    pr = ops.pairs(R, nb.idx[: s.n_rows], s.l0, 2.1 * s.l0, 4.01 * s.l0, "improved")
    n_lap = ops.number_density(pr.w_laplacian)
    surface = ops.number_density(pr.w_density) / m.density_ref.n0 < 0.8
    held = np.asarray(ppe.dry_wall_rows(pr.index, pr.w_laplacian, s.n_fluid))
    assert 0.3 * s.count(WALL) < held.sum() < s.count(WALL)  # most of the box is dry at t = 0
    free = ppe.assemble(pr.index, pr.w_laplacian, surface, n_lap, m.laplacian_ref.n0)
    system = ppe.assemble(pr.index, pr.w_laplacian, surface, n_lap, m.laplacian_ref.n0, None, jnp.asarray(held))
    A = np.asarray(ppe.dense_matrix(system))
    np.testing.assert_allclose(A, A.T, atol=1e-12 * np.abs(A).max())
    assert np.linalg.eigvalsh(A).min() > 0
    keep = ~held
    np.testing.assert_allclose(A[np.ix_(keep, keep)], np.asarray(ppe.dense_matrix(free))[np.ix_(keep, keep)],
                               atol=1e-12 * np.abs(A).max())
    assert not A[np.ix_(held, keep)].any() and not A[np.ix_(keep, held)].any()
    b = np.where(held, 0.0, rng.normal(size=s.n_rows))
    x, info = ppe.solve(system, jnp.asarray(b), jnp.zeros(s.n_rows), 1e-10, 2000)
    ref = np.zeros(s.n_rows)
    ref[keep] = np.linalg.solve(A[np.ix_(keep, keep)], b[keep])
    np.testing.assert_allclose(np.asarray(x), ref, atol=1e-8 * np.abs(ref).max())


def dam_break(dimension: int, **solver):
    """The dam break at coarse resolution: dam-break-2d at l0 = 0.04 m, or a 3D box 0.6 x 0.1 x
    0.3 m with a 0.15 x 0.1 x 0.2 m column at l0 = 0.025 m; the right-wall probe 1 cm up."""
    c = cases.get("dam-break-2d")
    if dimension == 2:
        c = c.override({"scene.l0": 0.04, "time.dt": 1e-3, "time.chunk_steps": 50})
    else:
        # wall particles: this file checks their dry rows (walls as planes: tests/test_walls.py)
        scene = dataclasses.replace(c.scene, dimension=3, tank=(0.6, 0.1, 0.3), l0=0.025,
                                    blocks=(((0.0, 0.0, 0.0), (0.15, 0.1, 0.2)),), walls="particles")
        c = dataclasses.replace(c, scene=scene, time=dataclasses.replace(c.time, dt=1e-3, chunk_steps=50),
                                probes=(cases.ProbeSpec("right-wall-pressure", "pressure", (0.6, 0.05, 0.01)),))
    if solver:
        c = dataclasses.replace(c, solver=c.solver.replace(**solver))
    return c


def run_with_reach(c, t_end=None, n_steps=None):
    """Run `c` with its probes and, per step, the distance from the right-wall probe's wall
    particles to the nearest fluid particle, and the lowest pressure anywhere."""
    scene, model, probes = c.build_parts()
    point = np.asarray(c.probes[0].position)
    sel = (scene.kind == WALL) & (np.linalg.norm(scene.position - point, axis=1) < 1.5 * scene.l0)
    walls, nf = jnp.asarray(scene.position[sel]), scene.n_fluid
    gap = pb.Probe("gap", lambda st: jnp.sqrt(jnp.min(jnp.sum((st.position[:nf, None] - walls) ** 2, -1))))
    lowest = pb.Probe("lowest", lambda st: jnp.min(st.pressure))
    lowest_wall = pb.Probe("lowest_wall", lambda st: jnp.min(jnp.where(jnp.asarray(scene.kind == WALL),
                                                                        st.pressure, jnp.inf)))
    r = Simulation(model, c.time.chunk_steps, [*probes, gap, lowest, lowest_wall]).run(t_end, n_steps=n_steps)
    assert r.ok, r.message
    return r, model.solver.operators.re_laplacian * scene.l0


@pytest.mark.parametrize("dimension, t_end", [(2, 0.5), pytest.param(3, 0.35, marks=pytest.mark.slow)])
def test_a_dry_wall_probe_reads_zero_until_fluid_is_within_reach(dimension, t_end):
    r, reach = run_with_reach(dam_break(dimension), t_end)
    p, gap = r.probes["right-wall-pressure"], r.probes["gap"]
    dry = gap > reach
    assert dry[:10].all() and not dry[-10:].all()  # dry at first, the front arrives in the run
    assert np.all(p[dry] == 0.0)  # exactly: held rows are not solved for
    assert p[~dry].max() > 1000.0  # and the impact is read (kPa: rho g H is 4.9 kPa in 2D)
    # what is written is the pressure the step applies: clamped at 0, so no suction anywhere
    assert r.probes["lowest"].min() >= 0.0


def test_without_the_clamp_the_fluid_may_pull_but_a_dry_wall_still_reads_zero():
    # a few steps only: without the clamp a lattice start blows up within 10 steps (Courant)
    r, reach = run_with_reach(dam_break(2, clamp_negative_pressure=False), n_steps=5)
    assert (r.probes["gap"] > reach).all()
    assert np.all(r.probes["right-wall-pressure"] == 0.0)
    assert r.probes["lowest"].min() < 0.0  # the raw solve's suction is kept when asked for
