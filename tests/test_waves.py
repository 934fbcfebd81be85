"""Free-surface waves against linear theory (the full checks behind `slow`,
`make test-slow`, a coarse guard in the default suite). With the uncorrected operators (eqs. 5-6)
they failed: waves 20-25% too fast and damped, the parametric mode decaying; the corrective
matrix fixed it (docs/method-choices.md, "The corrective matrix")."""
import numpy as np
import pytest

from jaxmps import analysis as an, cases, theory as th

W1 = th.omega_n(1, 1.0, 0.2)


def test_free_decay_period_at_coarse_resolution():
    # the default suite's guard against the wave defect: l0 = 0.02 m, 3.5 s (two periods) after the
    # case's 2 s settling, the period of the least-squares sinusoid through the side probe within
    # 8%. Measured +2.6% (the paper's scheme over round-off-level variants, default, float64,
    # cg_tol 1e-6, dt 1.9 / 2.1 ms: +4.4 / +5.4 / +3.9 / +3.5 / +3.8%; its uncorrected operators:
    # -23%; two zero-crossing periods of its records scattered from +1.7% to +11.7%, a jittering
    # surface read at a few samples). The 3% check is the slow test below.
    r = cases.get("free-decay-2d").run(3.5)
    assert r.ok, r.message
    period = 2 * np.pi / an.fitted_frequency(r.time, r.probes["side-column"], W1)
    assert period == pytest.approx(2 * np.pi / W1, rel=0.08)


@pytest.mark.slow
def test_free_decay_period_within_3_percent():
    # l0 = 0.01 m (dt 1e-3 s), 6 s: the period of the least-squares sinusoid through the side probe
    # (measured +2.6%; the paper's scheme +2.2%, its zero crossings +2.8%; the zero crossings over
    # three periods in benchmarks/results/accuracy.md for both schemes)
    r = cases.get("free-decay-2d").at_resolution(0.01).run(6.0)
    assert r.ok, r.message
    period = 2 * np.pi / an.fitted_frequency(r.time, r.probes["side-column"], W1)
    assert period == pytest.approx(2 * np.pi / W1, rel=0.03)


def heave_at(omega_v, kappa=0.4):
    return cases.get("parametric-2d").override({"motion.heave_omega": omega_v,
                                                 "motion.heave_amplitude": kappa * th.G / omega_v**2})


@pytest.mark.slow
def test_parametric_resonance_grows_inside_the_tongue_and_not_outside():
    # kappa_v = 0.4 at l0 = 0.02 m for 10 s, the 3 mm mode-1 start: at omega_v = 2 omega_1 linear
    # theory grows at kappa omega_1 / 4 = 0.41 1/s less the damping (measured +0.25 1/s at
    # 1.007 omega_1; the paper's scheme +0.22-0.28); at 1.25 x 2 omega_1, beyond the tongue's upper
    # edge (1.10 x), nothing grows (measured -0.08 1/s; the paper's -0.14)
    lo, hi = th.first_tongue(W1, 0.4)
    assert lo < 2 * W1 < hi < 2.5 * W1
    inside = heave_at(2 * W1).run(10.0)
    outside = heave_at(2.5 * W1).run(10.0)
    assert inside.ok and outside.ok, (inside.message, outside.message)
    x = inside.probes["side-column"]
    assert an.envelope_growth_rate(inside.time, x, (2.0, 10.0)) > 0.1
    assert an.dominant_frequency(inside.time, x, unit=W1, min_omega=0.5) == pytest.approx(1.0, abs=0.1)
    assert an.envelope_growth_rate(outside.time, outside.probes["side-column"], (2.0, 10.0)) < 0.05
