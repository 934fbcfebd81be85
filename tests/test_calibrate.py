"""Calibration: the twin experiment recovers sigma (Adam and Gauss-Newton), the standard error
covers the truth as often as it should, records load as they come (CSV of any sampling, run
files), offsets and a clock shift are fitted, the gradient's memory is estimated and planned
before compiling, and bad input fails before anything compiles.

Twin experiment: data from `drop-coarse-2d` (R = 5 l0, float64) at sigma = 0.0728 N/m over its
40-step window (0.08 s, a quarter of the mode-2 period). Adam from 0.2 N/m (a factor 2.75 off)
must land within 5% in at most 30 iterations (measured: +1.4%, the lowest loss at iteration 14:
the fit returns the lowest loss seen); Gauss-Newton, the default, within 0.5% from 0.2 and 0.03
in at most 8 (measured: 0.0728 from both in 4)."""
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
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, iterations=30, method="adam",
                           horizon=False, uncertainty=False, on_iteration=lambda k, v, loss: seen.append(loss))
    sigma = result.parameters["fluid.surface_tension"]
    assert sigma == pytest.approx(TRUE_SIGMA, rel=0.05), result.message
    # the result is the lowest loss seen (the last iterate may have walked off: the paper's scheme 0.088)
    best = int(np.argmin(result.history["loss"]))
    assert result.history["loss"][best] < 1e-2 * result.history["loss"][0]
    assert sigma == result.history["fluid.surface_tension"][best]
    assert len(seen) == len(result.history["loss"]) <= 30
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
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, iterations=60, method="adam")
    assert result.parameters["fluid.surface_tension"] == pytest.approx(TRUE_SIGMA, rel=0.02), result.message


@pytest.mark.slow  # a 300-step run and two Gauss-Newton fits (150 and 300 steps): about 60 s on 2 cores
def test_continuation_fits_two_mode_2_periods_from_far():
    """Reference: the twin data's own sigma. Over two mode-2 periods (300 steps) from 0.2 N/m the
    loss has other minima (the model at 0.2 oscillates 1.66 times as fast: its phase slips a
    whole period): Gauss-Newton over the whole window stalls (2.31 -> 2.31) and Adam walks to
    0.279 (+284%; benchmarks/results/stable/gradient_cost.md, drop-window). With continuation
    the first period's fit starts the whole window's: measured 0.0728000 both (-0.000%). Bound: 2%."""
    from jaxmps import casefile
    case = casefile.apply_sets(cases.get("drop-coarse-2d"), ["time.t_end=0.6"])
    truth = case.run()
    assert truth.ok and len(truth.time) == 300
    data = calibrate.data_from_arrays(truth.time, {"column": truth.probes["column"]})
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, continuation=(0.5,), uncertainty=False)
    assert result.parameters["fluid.surface_tension"] == pytest.approx(TRUE_SIGMA, rel=0.02), result.message
    assert result.notes[0].startswith("continuation: the window's first 0.5")


def test_continuation_runs_its_stages_in_turn(twin):
    """Each stage starts from the last one's fit; the result keeps the caller's start, every
    stage's history and a note per earlier stage; bad fractions and a prepared objective with
    continuation are refused before anything compiles."""
    case, data = twin
    seen = []
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, continuation=(0.5,), iterations=8,
                           uncertainty=False, horizon=False, on_iteration=lambda k, v, loss: seen.append(k))
    assert result.start == {"fluid.surface_tension": 0.2}
    assert result.parameters["fluid.surface_tension"] == pytest.approx(TRUE_SIGMA, rel=0.005), result.message
    history = result.history["fluid.surface_tension"]
    assert history[0] == 0.2 and len(history) == len(seen) == len(result.history["loss"])
    restart = [k for k in range(1, len(seen)) if seen[k] == 0]
    assert len(restart) == 1  # the whole window's stage starts where the half window's ended
    assert len(result.notes) == 1 and "first 0.5 (0.002..0.041 s)" in result.notes[0]
    first_stage = float(result.notes[0].split("-> fluid.surface_tension = ")[1].split()[0])
    assert history[restart[0]] == pytest.approx(first_stage, rel=1e-5)  # the note's 6 digits
    for bad in ((0.5, 0.3), (1.0,), (), "half"):
        with pytest.raises(ValueError, match="continuation = .* must be fractions of the window"):
            calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, continuation=bad)
    with pytest.raises(ValueError, match="a prepared objective"):
        calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, continuation=(0.5,), prepared=object())


@pytest.fixture(scope="module")
def prepared(twin):
    """One forward-mode objective of the twin scene, compiled once and reused across records."""
    case, data = twin
    return calibrate.objective(case, data, {"fluid.surface_tension": 0.1}, reverse=False)


def test_gauss_newton_twin_from_both_sides(twin, prepared):
    """Gauss-Newton (the default) on the noise-free twin: from 0.2 and 0.03 N/m (factors 2.75
    and 1/2.4) within 0.5% in at most 8 iterations (measured: 0.0728 from both, 4-6
    iterations; Adam from 0.2 needs 60 and lands 1.4% off: benchmarks/results/fit_uncertainty.md)."""
    case, data = twin
    for start in (0.2, 0.03):
        result = calibrate.fit(case, data, {"fluid.surface_tension": start}, horizon=False, prepared=prepared)
        assert result.converged, result.message
        assert result.parameters["fluid.surface_tension"] == pytest.approx(TRUE_SIGMA, rel=0.005)
        assert len(result.history["loss"]) <= 8


def test_standard_error_covers_the_truth(twin, prepared):
    """Coverage: 20 records of the twin with Gaussian noise of 5% of the probe's peak-to-peak
    spread (seeds 0-19); the interval of 2 standard errors must hold the truth in at least 16
    (95% expected: P(at most 15 of 20) = 1.6%; measured 17 here, and 36 of 40 seeds in
    fit_uncertainty.md), and the fitted values' scatter must match the mean standard error
    within a factor 1.6 (measured 0.97-1.02), so an interval too wide cannot pass either."""
    case, data = twin
    truth = data.values["column"]
    values, errors = [], []
    for seed in range(20):
        noisy = truth + 0.05 * np.ptp(truth) * np.random.default_rng(seed).standard_normal(truth.shape)
        result = calibrate.fit(case, calibrate.data_from_arrays(data.time, {"column": noisy}),
                               {"fluid.surface_tension": 0.1}, horizon=False, prepared=prepared)
        values.append(result.parameters["fluid.surface_tension"])
        errors.append(result.uncertainty["fluid.surface_tension"])
        assert 0 < result.noise["column"] < 0.1 * np.ptp(truth)
    values, errors = np.asarray(values), np.asarray(errors)
    inside = int(np.sum(np.abs(values - TRUE_SIGMA) < 2 * errors))
    assert inside >= 16, (inside, values, errors)
    assert 1 / 1.6 < values.std(ddof=1) / errors.mean() < 1.6


def test_fit_output_file(twin, prepared, tmp_path):
    case, data = twin
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.1}, iterations=2, horizon=False, prepared=prepared)
    calibrate.write(tmp_path / "fit.h5", result, case, data)
    from jaxmps.io import read_case
    from jaxmps.plots import plot_fit
    with h5py.File(tmp_path / "fit.h5") as f:
        assert len(f["history/loss"]) == 2
        np.testing.assert_array_equal(f["data/column"][:], data.values["column"])
        assert f["uncertainty/fluid.surface_tension"][()] == result.uncertainty["fluid.surface_tension"] >= 0
        assert f["model/time"].shape == f["model/column"].shape
        fitted = read_case(f)
    assert fitted.fluid.surface_tension == pytest.approx(result.parameters["fluid.surface_tension"])
    assert [p.name for p in plot_fit(tmp_path / "fit.h5")] == ["fit.png"]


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
    with pytest.raises(ValueError, match="row 2 .0.1 s. is not after row 1 .0.2 s.*strictly increasing"):
        calibrate.load_data(tmp_path / "back.csv")


def test_records_as_they_come(tmp_path):
    """Irregular times and gaps read as they are; every error names the line and the column."""
    (tmp_path / "lab.csv").write_text("# wave probes\nt, left, right\n0.0, 1.0, 2.0\n0.013, , 2.1\n"
                                      "0.05, 1.2, nan\n0.0501, 1.3, 2.3\n")
    d = calibrate.load_data(tmp_path / "lab.csv")
    np.testing.assert_array_equal(d.time, [0.0, 0.013, 0.05, 0.0501])
    np.testing.assert_array_equal(np.isnan(d.values["left"]), [False, True, False, False])
    np.testing.assert_array_equal(np.isnan(d.values["right"]), [False, False, True, False])
    for text, match in [("t,left\n0,1\n0.1,1.5x\n", r"line 3, column 'left': '1.5x' is not a number"),
                        ("t,left\n0,1\n0.1,1,2\n", "line 3 has 3 cells where the header has 2"),
                        ("t,left\n0,1\n,2\n", "line 3: the time cell is empty"),
                        ("t,left\n0,1\n0.1,\n", "probe 'left' has 1 samples"),
                        ("t,left\n0,1\n0.1,inf\n", "probe 'left' is inf at row 1")]:
        (tmp_path / "bad.csv").write_text(text)
        with pytest.raises(ValueError, match=match):
            calibrate.load_data(tmp_path / "bad.csv")


def test_offset_and_clock_shift_of_an_irregular_record(twin):
    """The twin as a lab might hand it over: on a clock that started 11 ms before the model's,
    sampled at irregular times (every other step, then every third) with gaps, reading 0.4 mm at
    the model's zero. Fitted together from 0.1 N/m: sigma within 0.5%, the shift within a tenth of
    a step (0.2 ms) and the offset within 1% of the record's spread (measured: 0.0728, 0.0110 s,
    0.40 mm, 4 iterations); a known offset (offset={probe: value}) is removed from the record."""
    case, data = twin
    keep = np.r_[np.arange(0, 20, 2), np.arange(21, 40, 3)]
    values = data.values["column"][keep] + 4e-4
    values[[3, 9]] = np.nan
    record = calibrate.data_from_arrays(data.time[keep] + 0.011, {"column": values})
    result = calibrate.fit(case, record, {"fluid.surface_tension": 0.1}, offset="fit", time_shift=(0.005, 0.02),
                           window=(0.02, 1.0), horizon=False)
    assert result.parameters["fluid.surface_tension"] == pytest.approx(TRUE_SIGMA, rel=0.005), result.message
    assert result.time_shift == pytest.approx(0.011, abs=2e-4)
    assert result.offsets["column"] == pytest.approx(4e-4, abs=0.01 * np.ptp(data.values["column"]))
    assert set(result.estimated) == {"fluid.surface_tension", "time_shift", "offset:column"}
    removed, _ = calibrate.check_options(case, record, offset={"column": 4e-4})  # a known offset: removed
    np.testing.assert_allclose(removed.values["column"], values - 4e-4)
    with pytest.raises(ValueError, match="before the model's start"):
        calibrate.check_options(case, record, time_shift=(0.0, 0.03))


def test_sigma_and_density_of_a_drop_cannot_be_told_apart(twin, prepared):
    """Without gravity a drop's motion depends on sigma / rho only: fitting both must say the
    data cannot tell them apart (and still land on the right ratio)."""
    case, data = twin
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.1, "fluid.density": 800.0}, horizon=False)
    assert "cannot tell" in result.message
    ratio = result.parameters["fluid.surface_tension"] / result.parameters["fluid.density"]
    assert result.correlation is not None and not np.isfinite(result.uncertainty["fluid.density"])
    assert ratio == pytest.approx(TRUE_SIGMA / 1000.0, rel=0.01)


def test_sigma_and_viscosity_from_one_drop_record():
    """Over a whole mode-2 period (150 steps) with nu = 1e-4 m^2/s and 5% noise, sigma and
    viscosity are told apart (correlation 0.47 measured) and each lands within 3 standard errors
    (measured +0.3 and -0.6 SE: fit_uncertainty.md)."""
    from jaxmps import casefile
    nu = 1e-4
    case = casefile.apply_sets(cases.get("drop-coarse-2d"), ["time.t_end=0.3", f"fluid.viscosity={nu}"])
    truth = case.run()
    column = truth.probes["column"]
    noisy = column + 0.05 * np.ptp(column) * np.random.default_rng(0).standard_normal(column.shape)
    result = calibrate.fit(case, calibrate.data_from_arrays(truth.time, {"column": noisy}),
                           {"fluid.surface_tension": 0.1, "fluid.viscosity": 2 * nu}, horizon=False)
    se = result.uncertainty
    assert abs(result.parameters["fluid.surface_tension"] - TRUE_SIGMA) < 3 * se["fluid.surface_tension"]
    assert abs(result.parameters["fluid.viscosity"] - nu) < 3 * se["fluid.viscosity"]
    assert abs(result.correlation[0, 1]) < 0.9 and "cannot" not in result.message


def test_memory_estimate_against_xla_and_nested_checkpoints(twin):
    """gradient_memory's estimate (a trace, no compile) within 2x of XLA's reported temporaries,
    plain and with nested checkpoints (measured 1.17 and 1.09 here; drop-2d 1.19-1.23 in
    fit_uncertainty.md); the nested blocks give the same gradient (float64, to round-off)."""
    import jax
    import jax.numpy as jnp
    from jaxmps import gradient_memory
    case, _ = twin
    sim = Simulation(case)
    params = sim.params()
    grads = []
    for checkpoints in (None, (8, 3)):
        plan = gradient_memory.plan(sim, 40, checkpoint_every=checkpoints, memory_limit=1e12)

        def loss(p):
            return jnp.sum(sim.rollout(p, 40, checkpoint_every=checkpoints).probes["column"] ** 2)
        compiled = jax.jit(jax.grad(loss)).lower(params).compile()
        xla = compiled.memory_analysis().temp_size_in_bytes
        assert 0.5 < plan.estimate_bytes / xla < 2.0, (checkpoints, plan.estimate_bytes, xla)
        grads.append(float(compiled(params).surface_tension))
    assert grads[1] == pytest.approx(grads[0], rel=1e-9)


def test_memory_plan_nests_and_refuses(twin):
    """The plan takes no checkpoints where they fit, one level, then nested levels as the budget
    shrinks, and refuses in one line (naming the window and the estimate) where none fits."""
    from jaxmps import gradient_memory
    case, data = twin
    sim = Simulation(case)
    R, C = gradient_memory.step_costs(sim)
    n = 4000
    assert gradient_memory.plan(sim, n, memory_limit=2 * n * R).checkpoint_every is None
    one = gradient_memory.plan(sim, n, memory_limit=3 * (n * C * R) ** 0.5)
    assert isinstance(one.checkpoint_every, int) and one.estimate_bytes <= one.budget_bytes
    two = gradient_memory.plan(sim, n, memory_limit=one.estimate_bytes * 0.6)
    assert isinstance(two.checkpoint_every, tuple) and two.estimate_bytes <= two.budget_bytes
    with pytest.raises(ValueError, match=r"over 4000 steps needs about .* more than 1 MB"):
        gradient_memory.plan(sim, n, memory_limit=1e6)
    with pytest.raises(ValueError, match="fit: the gradient over 40 steps"):
        calibrate.objective(case, data, {"fluid.surface_tension": 0.1}, memory_limit=1e6)


def test_compile_limit_and_horizon(twin):
    """A compile longer than compile_limit is refused in one line; the paper's scheme on the
    coarse drop has a gradient horizon shorter than its 40-step window (tangent growth 0.47 per
    step: docs/calibration.md), which the note says, offering segment_steps."""
    from jaxmps import casefile
    case, data = twin
    with pytest.raises(ValueError, match="took longer than compile_limit = 0.001 s"):
        calibrate.fit(case, data, {"fluid.surface_tension": 0.1}, compile_limit=0.001, horizon=False)
    paper = casefile.apply_sets(case, ['solver.method.scheme="paper"'])
    lam, horizon = calibrate.gradient_horizon(paper)
    assert horizon < 40 and lam > 0.25
    note = calibrate.horizon_note(40, lam, horizon)
    assert "longer than this scene's gradient horizon" in note and "segment_steps=" in note


@pytest.mark.parametrize("params, kw, match", [
    ({"fluid.surface_tension": -0.1}, {}, "positive number"),
    ({"scene.l0": 0.01}, {}, "not a fittable parameter"),
    ({"motion.heave_omega": 8.0}, {}, "has no heave"),
    ({"fluid.surface_tension": 0.1}, {"window": (5.0, 6.0)}, "holds 0 samples of probe .column."),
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


def test_no_progress_beyond_the_horizon_is_not_convergence(twin, prepared, monkeypatch):
    """Past the gradient horizon Gauss-Newton's steps shrink because the Jacobian explodes, not
    because the loss is at its minimum (seen: drop-2d's own 4,000-step record from 0.182 N/m,
    'converged' after one step at the start value with a loss of 30): a fit whose loss did not fall
    over a window longer than the horizon says it stalled. Stubbed here: a horizon of 10 steps, and
    a Jacobian 1e6 times too large (g x 1e6, H x 1e12, as an exploding tangent makes them)."""
    case, data = twin
    normal = calibrate._normal_equations

    def exploded(*args):
        g, h = normal(*args)
        return 1e6 * g, 1e12 * h
    monkeypatch.setattr(calibrate, "gradient_horizon", lambda case: (1.0, 10.0))
    monkeypatch.setattr(calibrate, "_normal_equations", exploded)
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.1}, prepared=prepared, uncertainty=False)
    assert not result.converged and "stalled" in result.message and "4.0 times the gradient horizon" in result.message
    assert any("longer than this scene's gradient horizon" in n for n in result.notes)
    assert result.parameters["fluid.surface_tension"] == pytest.approx(0.1, rel=1e-3)
