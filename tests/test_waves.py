"""Free-surface waves against linear theory (issue 3's acceptance). Both fail today: the wave
defect in docs/method-choices.md (waves about 25% too fast and strongly damped). They are
marked xfail(strict=True) behind `slow`, so `make test-slow` shows them, and the day the
defect is fixed they pass, turn into errors (XPASS strict) and the marker must go."""
import numpy as np
import pytest

from jaxmps import analysis as an
from jaxmps import cases
from jaxmps import theory as th

W1 = th.omega_n(1, 1.0, 0.2)


def run_case(name, t_end):
    r = cases.get(name).run(t_end)
    assert r.ok, r.message
    return r


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="free-surface wave defect: period 0.77-0.85 of linear theory (measured)")
def test_free_decay_period_within_3_percent():
    r = run_case("free-decay-2d", 6.0)
    period = an.zero_crossing_period(r.time, r.probes["side-column"])
    assert period == pytest.approx(2 * np.pi / W1, rel=0.03)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="free-surface wave defect: parametric mode decays (measured -0.15 1/s)")
def test_parametric_resonance_grows_inside_the_tongue():
    lo, hi = th.first_tongue(W1, 0.4)
    assert lo < 2 * W1 < hi  # the case's forcing is inside the first tongue
    r = run_case("parametric-2d", 10.0)
    x = r.probes["side-column"]
    assert an.envelope_growth_rate(r.time, x, (2.0, 10.0)) > 0.05
    assert an.dominant_frequency(r.time, x, unit=W1, min_omega=0.5) == pytest.approx(1.0, abs=0.1)
