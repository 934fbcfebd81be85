"""Tank motion formulas (exact derivatives of the displacements) and the signal analysis on
synthetic signals with known answers."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import analysis as an, cases
from jaxmps.motion import Motion, history_from_displacement
from jaxmps.params import Params, of_case
from jaxmps.theory import damped_mathieu, mathieu_floquet_rate


def test_heave_gives_the_modulated_gravity():
    m = Motion(2, heave=True)
    e = Params(heave_amplitude=0.02, heave_omega=8.0)
    for t in (0.0, 0.1, 0.37):
        a = m.tank_acceleration(jnp.asarray(t), e)
        # g_eff,z = -g (1 - kappa cos(omega t)) means a_tank,z = -a_v omega^2 cos(omega t)
        assert float(a[1]) == pytest.approx(-0.02 * 64.0 * np.cos(8.0 * t), rel=1e-5)
        assert float(a[0]) == 0.0


def test_sway_switches_off_smoothly_and_stays_off():
    m = Motion(3, sway=True)
    w = 4.14
    e = Params(sway_amplitude=2e-4, sway_omega=w, sway_duration=2.0)
    acc = jax.vmap(lambda t: m.tank_acceleration(t, e))(jnp.linspace(0.0, 3.0, 3001))
    ax = np.asarray(acc[:, 0])
    assert np.abs(ax[:450]).max() == pytest.approx(2e-4 * w * w, rel=0.02)  # full amplitude before the taper (t < 0.48 s)
    assert np.abs(ax[2001:]).max() == 0.0  # off after the duration
    assert np.abs(np.diff(ax)).max() < 2e-4 * w**3 * 1e-3 * 3  # continuous (no jump at the taper)
    assert np.abs(np.asarray(acc[:, 1:])).max() == 0.0


def test_history_interpolates_and_matches_the_displacement():
    t = np.linspace(0.0, 2.0, 401)
    x = np.stack([0.01 * np.sin(3 * t), np.zeros_like(t)], axis=1)
    acc = history_from_displacement(t, x)
    m = Motion(2, history_time=t, history_acceleration=acc)
    got = float(m.tank_acceleration(jnp.asarray(1.234), Params())[0])
    assert got == pytest.approx(-0.09 * np.sin(3 * 1.234), rel=1e-3)


def test_excitation_is_differentiable():
    m = Motion(2, heave=True)
    f = lambda av: m.tank_acceleration(jnp.asarray(0.3), Params(heave_amplitude=av, heave_omega=8.0))[1]
    assert float(jax.grad(f)(0.02)) == pytest.approx(-64.0 * np.cos(2.4), rel=1e-5)


def test_spectrum_peak_period_and_growth_on_synthetic_signals():
    t = np.arange(0, 40, 1e-2)
    w1 = 4.143
    x = np.exp(0.05 * t) * np.sin(w1 * t) + 0.3 * np.sin(2 * w1 * t + 0.4)
    assert an.dominant_frequency(t, x, unit=w1) == pytest.approx(1.0, abs=0.01)
    assert an.envelope_growth_rate(t, np.exp(0.05 * t) * np.sin(w1 * t)) == pytest.approx(0.05, rel=0.05)
    assert an.zero_crossing_period(t, np.sin(w1 * t)) == pytest.approx(2 * np.pi / w1, rel=1e-3)
    om, amp = an.spectrum(t, np.sin(2 * w1 * t), unit=w1)
    assert om[np.argmax(amp)] == pytest.approx(2.0, abs=0.02)


def test_named_cases_exist_and_build():
    names = set(cases.CASES)
    for n in ("still-water-2d", "free-decay-2d", "dam-break-2d", "parametric-2d",
              "faraday-validation-probe-2d", "faraday-validation-mushroom-2d", "faraday-amplitude-small-2d",
              "faraday-amplitude-large-2d", "faraday-validation-probe-3d", "faraday-amplitude-large-3d"):
        assert n in names
    c = cases.get("faraday-amplitude-large-2d")
    assert c.motion.heave_amplitude == 0.025 and c.motion.sway_amplitude == 0.0002
    scene, model, probes = c.build_parts()
    e = of_case(c, model.solver.dtype)
    assert model.tank_acceleration is not None and float(e.heave_amplitude) == pytest.approx(0.025)
    with pytest.raises(KeyError, match="did you mean 'dam-break-2d'"):
        cases.get("dam-brake-2d")


def test_fitted_frequency_reads_two_noisy_periods():
    # two periods of a slowly decaying wave with an offset, a drift and particle-scale noise (10% of
    # the amplitude, white): the fit reads omega within 1% where zero crossings can be off by
    # several per cent; a guess 20% off still finds it
    rng = np.random.default_rng(3)
    w1 = 4.143
    t = np.arange(0.0, 2 * 2 * np.pi / w1, 2e-3)
    x = 0.005 * np.exp(-0.1 * t) * np.cos(w1 * t + 0.7) + 1e-4 + 2e-4 * t + 5e-4 * rng.standard_normal(t.size)
    assert an.fitted_frequency(t, x, 1.2 * w1, unit=w1) == pytest.approx(1.0, abs=0.01)
    assert an.fitted_frequency(t, np.cos(w1 * t), w1) == pytest.approx(w1, rel=1e-6)


@pytest.mark.parametrize("tune, kappa, d", [(1.0, 0.2, 0.01), (1.02, 0.2, 0.02), (0.97, 0.4, 0.05), (1.1, 0.2, 0.01)])
def test_floquet_fit_reads_the_growth_of_a_heaved_mode(tune, kappa, d):
    # reference: the Floquet exponent of the same equation (theory.mathieu_floquet_rate: the
    # monodromy matrix over a heave period, no averaging); the record starts from rest at a
    # displacement, a mix of the growing and the decaying solutions, which an envelope fit
    # reads as a slower growth. Tolerance 0.006 1/s: the averaging's error at kappa 0.4, 1.5%
    w0 = 4.0
    W = 2 * w0 * tune
    dt = 2 * np.pi / W / 400
    exact = mathieu_floquet_rate(W, w0, kappa, d, steps=400)
    n = int(round(10.0 / dt))
    t, x = np.arange(n + 1) * dt, damped_mathieu(W, w0, kappa, d, (1.0, 0.0), dt, n)[:, 0]
    fit = an.floquet_fit(t, x, W, (1.0, 9.0))
    assert fit.growth == pytest.approx(exact, abs=0.006)
    assert fit.detuning == pytest.approx(w0 - W / 2, abs=0.03 + 0.1 * abs(w0 - W / 2))
    if tune == 1.0:  # at the tongue's centre both solutions show: drive and damping separate
        assert fit.drive == pytest.approx(kappa * w0 / 4, rel=0.05)
        assert fit.damping == pytest.approx(d, abs=0.006)
    if tune == 1.1:  # outside the tongue: the mode rotates and decays at its damping
        assert fit.growth == pytest.approx(-d, abs=0.003)
