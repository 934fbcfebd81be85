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


@pytest.mark.parametrize("n, h", [(1, 0.2), (2, 0.2), (1, 0.05), (3, 1.0)])
def test_viscous_damping_against_the_dissipation_integrals(n, h):
    # the closed form against the dissipation of the potential flow integrated on a grid from
    # finite differences of phi (not from the closed-form integrals): bulk 2 mu e:e at the phase
    # of largest speed, times 1/2 for its time average; the Stokes layers' time-averaged
    # rho sqrt(nu w / 2) |U|^2 / 2 on the bottom and both side walls (U the slip amplitude);
    # over twice the energy (the kinetic energy at the phase of largest speed).
    # Tolerance 1e-3: second-order differences and trapezoid sums on a 801 x 801 grid.
    import numpy as np
    B, nu, g = 1.0, 1e-6, 9.81
    k, w = n * math.pi / B, th.omega_n(n, B, h)
    x, z = np.linspace(0, B, 801), np.linspace(0, h, 801)
    X, Z = np.meshgrid(x, z, indexing="ij")
    phi = w / k * np.cosh(k * Z) / np.sinh(k * h) * np.cos(k * X)  # A = 1, speeds at their peak
    u, v = np.gradient(phi, x, axis=0), np.gradient(phi, z, axis=1)
    uxx, uxz, vzz = np.gradient(u, x, axis=0), np.gradient(u, z, axis=1), np.gradient(v, z, axis=1)
    area = lambda f: np.trapezoid(np.trapezoid(f, z, axis=1), x)
    bulk = 0.5 * 2 * nu * area(uxx**2 + vzz**2 + 2 * uxz**2)
    wall = 0.5 * math.sqrt(0.5 * nu * w) * (np.trapezoid(u[:, 0] ** 2, x) + np.trapezoid(v[0] ** 2, z)
                                            + np.trapezoid(v[-1] ** 2, z))
    energy = 0.5 * area(u**2 + v**2)  # per unit density
    assert th.viscous_damping(n, B, h, nu) == pytest.approx((bulk + wall) / (2 * energy), rel=1e-3)
    # water in the paper's tank: about 0.003 1/s, mostly the wall layers (bulk 2 nu k^2 = 2e-5)
    if (n, h) == (1, 0.2):
        assert th.viscous_damping(1, B, h, nu) == pytest.approx(0.00314, abs=1e-5)
