"""Dam break, 2D: a 0.25 m x 0.5 m column collapsing in a closed 1.0 m x 0.6 m box runs to
t = 1.0 s without blow-up: at l0 = 0.02 m in the default suite, at the case's l0 = 0.01 m
behind the `slow` marker (`make test-slow`). The impact on the right wall throws a run-up jet
of about 5 m/s (measured), which sets dt: the Courant bound 0.2 needs dt <= 0.2 l0 / 5 m/s.
The surge front against Martin & Moyce is in benchmarks/dam_break.py, not asserted here."""
import numpy as np
import pytest

from jaxmps import cases


def run_dam_break(l0, dt):
    c = cases.get("dam-break-2d").override({"scene.l0": l0, "time.dt": dt, "time.chunk_steps": 200})
    r = c.run(1.0)
    assert r.ok, r.message
    assert abs(float(r.state.time) - 1.0) < 1e-6
    assert len(r.diagnostics["cg_iterations"]) == int(r.state.step)
    assert r.diagnostics["cg_residual"].max() <= c.solver.pressure.cg_tol
    pos = np.asarray(r.state.position[: c.build_scene().n_fluid])
    assert np.isfinite(pos).all()
    assert (pos > 0).all() and (pos[:, 0] < 1.0).all() and (pos[:, 1] < 0.6).all()
    return r, pos


def test_dam_break_2d_coarse():
    r, pos = run_dam_break(0.02, 5e-4)
    assert r.diagnostics["max_speed"].max() > 2.0  # it did collapse and surge


@pytest.mark.slow
def test_dam_break_2d_case_resolution():
    c = cases.get("dam-break-2d")
    run_dam_break(c.scene.l0, c.time.dt)
