"""The user's surface: `import jaxmps` names, `Simulation(case)`, the parameter pytree, and the
pure `rollout` agreeing with the checked, chunked `run` on the same steps."""
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxmps


def test_import_is_cheap_and_names_load_on_use():
    code = "import sys, jaxmps; assert 'jax' not in sys.modules; jaxmps.Simulation; assert 'jax' in sys.modules"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
    for name in ("cases", "Case", "Simulation", "Setup", "Rollout", "Params", "stepper", "rollout", "allocate",
                 "sweep", "fit", "load_data", "gradient_plan", "theory", "casefile"):
        assert getattr(jaxmps, name) is not None and name in dir(jaxmps)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        jaxmps.nope


def test_params_name_the_case_fields():
    from jaxmps.params import CASE_FIELDS
    from jaxmps.sweep import TRACED
    assert set(CASE_FIELDS) == set(TRACED)
    sim = jaxmps.Simulation(jaxmps.cases.get("parametric-2d").override({"scene.l0": 0.05, "time.dt": 0.005,
                                                                        "time.settle": 0.0}))
    p = sim.params()
    # float32 leaves
    assert float(p.heave_amplitude) == pytest.approx(sim.case.motion.heave_amplitude, rel=1e-6)
    assert float(p.gravity) == pytest.approx(9.81, rel=1e-6)
    assert float(p.heave_omega) == pytest.approx(sim.case.motion.heave_omega, rel=1e-6)
    assert all(jax.numpy.shape(v) == () and v.dtype == jax.numpy.float32 for v in p)


def test_rollout_equals_the_checked_run_and_reports_ok():
    # float64 with a tight solve: the two paths compile differently (sum orders), and a float32
    # pressure solve at 1e-5 would leave differences of that size in the readings
    case = jaxmps.cases.get("still-water-2d").override({"scene.l0": 0.05, "time.dt": 0.005, "time.chunk_steps": 10,
                                                        "solver.compile.precision": "float64", "solver.pressure.cg_tol": 1e-12})
    sim = jaxmps.Simulation(case)
    out = jax.jit(lambda p: sim.rollout(p, 20))(sim.params())
    ran = sim.run(n_steps=20)
    assert ran.ok and bool(out.ok)
    for name, series in ran.probes.items():
        np.testing.assert_allclose(np.asarray(out.probes[name]), series, rtol=1e-8, atol=1e-9 * np.abs(series).max())
    np.testing.assert_allclose(np.asarray(out.state.position), np.asarray(ran.state.position), atol=1e-12)


def test_bad_simulation_input_is_named():
    case = jaxmps.cases.get("still-water-2d").override({"scene.l0": 0.05, "time.dt": 0.005})
    with pytest.raises(ValueError, match=r"probes: \['nope'\] are not probes of case 'still-water-2d'"):
        jaxmps.Simulation(case, probes=["nope"])
    sim = jaxmps.Simulation(case, probes=["centre"])
    assert [p.name for p in sim.probes] == ["centre"]
    with pytest.raises(ValueError, match="rollout: n_steps = 0 must be an integer >= 1"):
        sim.rollout(sim.params(), 0)
