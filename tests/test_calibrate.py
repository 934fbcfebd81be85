"""Calibration: the twin experiment recovers sigma, probe data load from CSV and run
files, and bad input fails before anything compiles.

Twin experiment: data from `drop-coarse-2d` (R = 5 l0, float64) at sigma = 0.0728 N/m over its
40-step window (0.08 s, a quarter of the mode-2 period); the fit starts at 0.2 N/m (a factor
2.75 off) and must land within 5% of the truth in at most 60 iterations (measured: +1.4%, the
lowest loss at iteration 14, the last iterate at -3.3%: the fit returns the lowest loss seen;
the paper's scheme: 0.35% at iteration 25, then uphill to 0.088; about 30 s on 2 cores). Over this window the gradient matches central finite
differences within 2-3% for sigma >= 0.05; from below (0.03) the gradients are noisy
(docs/calibration.md) and a start there lands 4% off, so the test starts from above."""
import dataclasses

import h5py
import numpy as np
import pytest

from jaxmps import calibrate, cases
from jaxmps.cases import ProbeSpec
from jaxmps.simulation import Simulation

TRUE_SIGMA = 0.0728


@pytest.fixture(scope="module")
def twin():
    case = cases.get("drop-coarse-2d")
    result = Simulation(case).run(t_end=case.time.t_end, throw=True)
    return case, calibrate.data_from_arrays(result.time, {"column": result.probes["column"]})


def test_twin_experiment_recovers_sigma(twin):
    case, data = twin
    seen = []
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, iterations=60,
                           on_iteration=lambda k, v, loss: seen.append(loss))
    sigma = result.parameters["fluid.surface_tension"]
    assert sigma == pytest.approx(TRUE_SIGMA, rel=0.05), result.message
    # the result is the lowest loss seen (the last iterate may have walked off: the paper's scheme 0.088)
    best = int(np.argmin(result.history["loss"]))
    assert result.history["loss"][best] < 1e-2 * result.history["loss"][0]
    assert sigma == result.history["fluid.surface_tension"][best]
    assert len(seen) == len(result.history["loss"]) <= 60
    assert np.all(result.history["fluid.surface_tension"] > 0)
    assert result.case(case).fluid.surface_tension == sigma
    # the fitted model follows the data
    err = np.abs(result.model["column"] - data.values["column"]).max()
    assert err < 0.1 * np.ptp(data.values["column"])


@pytest.mark.slow  # two 150-step runs and up to 60 gradients: about 50 s on 2 cores (make test-slow)
def test_stable_scheme_twin_over_a_whole_mode_2_period():
    """Reference: the twin data's own sigma. With the stable scheme the exact, untruncated
    gradient over a whole mode-2 period (150 steps) recovers sigma from 0.2 N/m: measured
    0.07298 (+0.25%, the lowest loss at iteration 14; from 0.03: +0.01%), where the paper's scheme
    stops at 0.158 (benchmarks/results/stable/gradient_cost.md, gradient_cost.md). Bound: 2%."""
    from jaxmps import casefile
    case = casefile.apply_sets(cases.get("drop-coarse-2d"), ['solver.method.scheme="stable"', "time.t_end=0.3"])
    truth = case.run()
    assert truth.ok and len(truth.time) == 150
    data = calibrate.data_from_arrays(truth.time, {"column": truth.probes["column"]})
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, iterations=60)
    assert result.parameters["fluid.surface_tension"] == pytest.approx(TRUE_SIGMA, rel=0.02), result.message


def test_fit_output_file(twin, tmp_path):
    case, data = twin
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.1}, iterations=2)
    calibrate.write(tmp_path / "fit.h5", result, case, data)
    from jaxmps.io import read_case
    with h5py.File(tmp_path / "fit.h5") as f:
        assert len(f["history/loss"]) == 2
        np.testing.assert_array_equal(f["data/column"][:], data.values["column"])
        fitted = read_case(f)
    assert fitted.fluid.surface_tension == pytest.approx(result.parameters["fluid.surface_tension"])


def test_data_from_csv_and_run_file(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    eta = np.sin(t)
    (tmp_path / "named.csv").write_text("# a probe record\nt,side,other\n" +
                                        "\n".join(f"{a},{b},{2 * b}" for a, b in zip(t, eta)))
    d = calibrate.load_data(tmp_path / "named.csv")
    assert set(d.values) == {"side", "other"}
    np.testing.assert_allclose(d.values["side"], eta)
    assert set(calibrate.load_data(tmp_path / "named.csv", probe="other").values) == {"other"}
    (tmp_path / "bare.csv").write_text("\n".join(f"{a} ,{b}" for a, b in zip(t, eta)))
    with pytest.raises(ValueError, match="say which probe"):
        calibrate.load_data(tmp_path / "bare.csv")
    np.testing.assert_allclose(calibrate.load_data(tmp_path / "bare.csv", probe="side").values["side"], eta)
    with h5py.File(tmp_path / "run.h5", "w") as f:
        f["probes/time"] = t
        f["probes/side"] = eta
        f["probes/far"] = eta
    d = calibrate.load_data(tmp_path / "run.h5", probe="side")
    assert list(d.values) == ["side"] and d.source.endswith("run.h5")
    with pytest.raises(ValueError, match="'nope' is not in"):
        calibrate.load_data(tmp_path / "run.h5", probe="nope")
    (tmp_path / "back.csv").write_text("t,side\n0,1\n0.2,1\n0.1,1\n")
    with pytest.raises(ValueError, match="strictly increasing"):
        calibrate.load_data(tmp_path / "back.csv")


@pytest.mark.parametrize("params, kw, match", [
    ({"fluid.surface_tension": -0.1}, {}, "positive number"),
    ({"scene.l0": 0.01}, {}, "not a fittable parameter"),
    ({"motion.heave_omega": 8.0}, {}, "has no heave"),
    ({"fluid.surface_tension": 0.1}, {"window": (5.0, 6.0)}, "holds 0 data points"),
])
def test_bad_fit_input_is_named_before_compiling(twin, params, kw, match):
    case, data = twin
    with pytest.raises(ValueError, match=match):
        calibrate.objective(case, data, params, **kw)


def test_highest_particle_probe_is_refused(twin):
    case, data = twin
    coarse = dataclasses.replace(case, probes=(ProbeSpec("column", "wave", (0.0,)),))
    with pytest.raises(ValueError, match="piecewise constant"):
        calibrate.objective(coarse, data, {"fluid.surface_tension": 0.1})
    with pytest.raises(ValueError, match="not a probe of case"):
        calibrate.objective(case, data._replace(values={"elsewhere": data.values["column"]}),
                            {"fluid.surface_tension": 0.1})
