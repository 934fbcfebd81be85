"""The run loop: neighbour overflow repaired, failures stop with a message and keep the last
good state, and runs are deterministic."""
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import cases
from jaxmps.checks import COURANT, NONFINITE
from jaxmps.config import Solver
from jaxmps.params import of_model
from jaxmps.results import RunFailed
from jaxmps.simulation import Simulation
from jaxmps.step import make_model


def dam_break(l0=0.02, dt=1e-3, **solver):
    c = cases.get("dam-break-2d").override({"scene.l0": l0})
    s = c.build_scene()
    return s, make_model(s, c.fluid, Solver().replace(**solver), dt)


def test_neighbour_overflow_is_repaired_and_equals_ample_capacity():
    # float64 with a tight solve, so that summation-order differences (the two lists pad
    # differently) stay at round-off instead of being amplified by a tolerance-sized noise
    s, small = dam_break(capacity_multiplier=0.5, precision="float64", cg_tol=1e-11)
    _, ample = dam_break(capacity_multiplier=2.0, precision="float64", cg_tol=1e-11)
    r_small = Simulation(small, 50).run(n_steps=100)
    r_ample = Simulation(ample, 50).run(n_steps=100)
    assert r_small.ok and r_ample.ok
    assert r_small.neighbor_reallocations >= 1 and r_ample.neighbor_reallocations == 0
    # the collapsing column amplifies round-off by about e^0.3 per step (measured with the paper's
    # scheme: 7e-15 m after 50 steps, 1e-12 after 100, 1.5e-6 to 2e-4 after 150 depending on the
    # discrete switches crossed), so the lists are compared at 100 steps, where the two runs still agree to
    # round-off; 1e-9 m is 1,000 times the measured difference there
    np.testing.assert_allclose(np.asarray(r_small.state.position), np.asarray(r_ample.state.position),
                               atol=1e-9)


def test_courant_bound_stops_before_blow_up():
    s, m = dam_break(dt=5e-3)
    r = Simulation(m, 20).run(t_end=1.0)
    assert r.status == COURANT
    assert "Courant" in r.message and "stopped at step" in r.message and "t = " in r.message
    assert np.isfinite(np.asarray(r.state.position)).all()
    assert r.diagnostics["courant"].max() <= m.solver.checks.courant_max  # only accepted steps are kept
    assert len(r.time) == int(r.state.step)
    with pytest.raises(RunFailed, match="Courant"):
        Simulation(m, 20).run(t_end=1.0, throw=True)


def test_non_finite_state_stops_and_keeps_last_good_state():
    s, m = dam_break()
    sim = Simulation(m, 10)
    good = sim.run(n_steps=10)
    phys = of_model(m)._replace(viscosity=jnp.asarray(np.nan, jnp.float32))
    r = sim.run(n_steps=10, state=good.state, params=phys)
    assert r.status == NONFINITE and "non-finite" in r.message and "step 11 " in r.message
    np.testing.assert_array_equal(np.asarray(r.state.position), np.asarray(good.state.position))


def test_deterministic():
    s, m = dam_break()
    a = Simulation(m, 25).run(n_steps=50)
    b = Simulation(m, 25).run(n_steps=50)
    np.testing.assert_array_equal(np.asarray(a.state.position), np.asarray(b.state.position))
    np.testing.assert_array_equal(a.diagnostics["cg_iterations"], b.diagnostics["cg_iterations"])


def test_chunking_does_not_change_the_result():
    s, m = dam_break()
    a = Simulation(m, 50).run(n_steps=50)
    b = Simulation(m, 20).run(n_steps=50)  # 20 + 20 + 10: a short last chunk
    assert a.ok and b.ok and int(b.state.step) == 50
    np.testing.assert_array_equal(np.asarray(a.state.position), np.asarray(b.state.position))


def test_capacity_exhausted_mid_run_is_repaired_and_equals_ample_capacity():
    """A run continued from a mid-run state (a dam break 100 steps in, off the lattice) with
    a neighbour list starved to half its row capacity and due for a rebuild: the overflow shows
    at the rebuild inside the next chunk, the host reallocates and reruns that chunk, and the
    result equals the same continuation with the ample list. Float64, 40 steps: the repaired
    list orders pairs differently, and this flow amplifies that round-off fast (measured with the
    paper's scheme, a fresh list against the carried one: 2e-14 m after 30 steps, 1.4e-11 m after 50, 1e-3 m after
    100: surface flags flip), so the tolerance 1e-6 l0 holds at 40 steps and not at 100."""
    s, m = dam_break(precision="float64", cg_tol=1e-11)
    first = Simulation(m, 50).run(n_steps=100)
    assert first.ok and first.neighbor_reallocations == 0
    sim = Simulation(m, 20)
    ample = first.neighbors
    half = ample.idx.shape[1] // 2
    starved = ample.set(idx=ample.idx[:, :half], reference_position=ample.reference_position + 10 * s.l0)
    a = sim.run(n_steps=40, state=first.state, neighbors=starved)
    b = sim.run(n_steps=40, state=first.state, neighbors=ample)
    assert a.ok and b.ok and int(a.state.step) == int(b.state.step) == 140
    assert a.neighbor_reallocations >= 1 and b.neighbor_reallocations == 0
    np.testing.assert_allclose(np.asarray(a.state.position), np.asarray(b.state.position), atol=1e-6 * s.l0)


def test_density_slots_hold_every_density_radius_pair():
    """The density-radius operators read only the first `density_slots` slots of each row
    (neighbors.py orders the rows at every rebuild): after a dam break's first 150 steps, with
    rebuilds on the way, every pair within the density radius is in those slots, and the slots
    are far fewer than the row's capacity."""
    s, m = dam_break()
    r = Simulation(m, 50).run(n_steps=150)
    assert r.ok
    nb = r.neighbors
    assert not np.array_equal(np.asarray(nb.reference_position), s.position)  # it rebuilt
    idx = np.asarray(nb.idx)
    pos = np.asarray(r.state.position)
    n = len(pos)
    valid = idx < n
    d = np.linalg.norm(pos[np.where(valid, idx, 0)] - pos[:, None, :], axis=-1)
    inside = valid & (d < m.solver.operators.re_density * s.l0)
    assert inside.any(axis=1).all()
    assert not inside[:, nb.density_slots:].any()
    assert nb.density_slots < 0.5 * idx.shape[1]  # 2D: about 25 of 85 measured


def test_too_few_density_slots_are_repaired_and_equal_ample_ones():
    # a list whose density slots are too few is detected at its next rebuild (forced here by a
    # far reference position) and reallocated; the run equals one that never lacked slots
    # to round-off (float64, tight solve; the reallocated list pads its rows differently, and
    # round-off grows through the surface switches as in the capacity test above: 1e-3 l0)
    s, m = dam_break(precision="float64", cg_tol=1e-11)
    sim = Simulation(m, 50)
    ample = sim.run(n_steps=100)
    state = sim.init_fn()
    nb = sim.model.neighbors.allocate(state.position)
    starved = nb.set(density_slots=4, reference_position=nb.reference_position + 10 * s.l0)
    r = sim.run(n_steps=100, neighbors=starved)
    assert r.ok and r.neighbor_reallocations >= 1 and r.neighbors.density_slots > 4
    np.testing.assert_allclose(np.asarray(r.state.position), np.asarray(ample.state.position),
                               atol=1e-3 * s.l0)
