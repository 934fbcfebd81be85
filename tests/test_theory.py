"""Linear theory against independent computations: the dispersion relation by hand, and the
first Mathieu tongue and its growth rate against a Floquet (monodromy-matrix) integration."""
import math

import pytest

from jaxmps import theory as th


def test_natural_frequencies_of_the_paper_tank():
    # the paper's tank: B = 1 m, h = 0.2 m gives omega_1 = 4.143 rad/s (period 1.517 s), omega_2 = 7.24 rad/s
    assert th.omega_n(1, 1.0, 0.2) == pytest.approx(4.143, abs=5e-4)
    assert 2 * math.pi / th.omega_n(1, 1.0, 0.2) == pytest.approx(1.517, abs=5e-4)
    assert th.omega_n(2, 1.0, 0.2) == pytest.approx(7.24, abs=5e-3)
    # a square tank's (1, 0) mode is the 2D mode 1; (1, 1) has k = pi sqrt(2)
    assert th.omega_mn(1, 0, 1.0, 1.0, 0.2) == pytest.approx(th.omega_n(1, 1.0, 0.2), rel=1e-12)
    k = math.pi * math.sqrt(2)
    assert th.omega_mn(1, 1, 1.0, 1.0, 0.2) == pytest.approx(math.sqrt(9.81 * k * math.tanh(0.2 * k)), rel=1e-12)


def test_kappa_amplitude_round_trip():
    # the paper's cases: a_v = 0.0045 m at 2 omega_2 is kappa_v = 0.096; 0.025 m is 0.534
    w = 2 * th.omega_n(2, 1.0, 0.2)
    assert th.kappa_from_amplitude(0.0045, w) == pytest.approx(0.096, abs=1e-3)
    assert th.kappa_from_amplitude(0.025, w) == pytest.approx(0.534, abs=1e-3)
    assert th.amplitude_from_kappa(th.kappa_from_amplitude(0.02, w), w) == pytest.approx(0.02, rel=1e-12)


@pytest.mark.parametrize("kappa", [0.05, 0.1, 0.3])
@pytest.mark.parametrize("ratio", [2.0, 1.97, 2.03])
def test_growth_rate_matches_floquet(kappa, ratio):
    w = th.omega_n(1, 1.0, 0.2)
    theory = th.growth_rate(ratio * w, w, kappa)
    floquet = th.mathieu_floquet_rate(ratio * w, w, kappa, steps=1500)
    # first-order small-q theory: error O(q^2) relative; measured 0.01-3% at these kappa
    assert theory == pytest.approx(floquet, rel=0.05, abs=2e-3 * kappa * w)


def test_damping_lowers_the_rate_and_closes_the_tongue():
    w = th.omega_n(1, 1.0, 0.2)
    d = 0.05
    assert th.growth_rate(2 * w, w, 0.1, d) == pytest.approx(th.mathieu_floquet_rate(2 * w, w, 0.1, d, 1500), rel=0.02)
    assert th.first_tongue(w, 0.1, damping=0.2) is None  # kappa omega / 4 = 0.104 < 0.2
    lo, hi = th.first_tongue(w, 0.1, damping=d)
    lo0, hi0 = th.first_tongue(w, 0.1)
    assert lo0 < lo < 2 * w < hi < hi0


@pytest.mark.parametrize("kappa", [0.1, 0.3])
def test_tongue_edges_are_where_floquet_growth_vanishes(kappa):
    w = th.omega_n(1, 1.0, 0.2)
    lo, hi = th.first_tongue(w, kappa)
    width = hi - lo
    # inside by 15% of the width it grows, outside by 15% it does not (first-order edges)
    assert th.mathieu_floquet_rate(lo + 0.15 * width, w, kappa, steps=1500) > 1e-3
    assert th.mathieu_floquet_rate(hi - 0.15 * width, w, kappa, steps=1500) > 1e-3
    assert th.mathieu_floquet_rate(lo - 0.15 * width, w, kappa, steps=1500) < 1e-3
    assert th.mathieu_floquet_rate(hi + 0.15 * width, w, kappa, steps=1500) < 1e-3
