"""Analysis of probe signals: spectrum, dominant frequency, fitted frequency, period, envelope growth rate,
the averaged dynamics of a parametrically driven mode."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


def spectrum(t, signal, *, unit: float = 1.0, detrend: bool = True):
    """One-sided amplitude spectrum of a uniformly sampled signal with a Hann window.
    Returns (omega / unit, amplitude); `unit` is e.g. omega_1 to read peaks in units of it."""
    t = np.asarray(t, float)
    x = np.asarray(signal, float)
    if detrend:
        x = x - x.mean()
    dt = np.median(np.diff(t))
    w = np.hanning(len(x))
    amp = 2.0 * np.abs(np.fft.rfft(x * w)) / w.sum()
    omega = 2.0 * np.pi * np.fft.rfftfreq(len(x), dt)
    return omega / unit, amp


def dominant_frequency(t, signal, *, unit: float = 1.0, min_omega: float = 0.0) -> float:
    """The spectral peak (omega / unit), refined by a parabola through the top three bins."""
    om, amp = spectrum(t, signal, unit=unit)
    ok = om * unit > min_omega
    k = int(np.argmax(np.where(ok, amp, -1.0)))
    if 0 < k < len(amp) - 1 and amp[k] >= amp[k - 1] and amp[k] >= amp[k + 1]:
        return float(om[k] + _parabola_shift(*amp[k - 1:k + 2]) * (om[1] - om[0]))
    return float(om[k])


def _parabola_shift(a, b, c):
    """Where the parabola through (-1, a), (0, b), (1, c) has its vertex, clipped to [-0.5, 0.5]."""
    curvature = a - 2 * b + c
    return float(np.clip(0.5 * (a - c) / curvature, -0.5, 0.5)) if curvature != 0 else 0.0


def zero_crossing_period(t, signal) -> float:
    """Mean period from upward zero crossings of the signal minus its mean (linear interpolation)."""
    t = np.asarray(t, float)
    x = np.asarray(signal, float) - np.mean(signal)
    i = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    if len(i) < 2:
        raise ValueError("zero_crossing_period: fewer than two upward zero crossings")
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    return float(np.mean(np.diff(tc)))


def fitted_frequency(t, signal, omega_guess: float, *, span: float = 0.3, unit: float = 1.0) -> float:
    """The angular frequency (omega / unit) of the sinusoid that best fits the signal in least
    squares, x ~ c0 + c1 t + a cos(omega t) + b sin(omega t), searched within omega_guess
    (1 +- span). It reads every sample, so on a short record of a noisy probe (two periods of a
    wave over a jittering surface) it scatters less than zero crossings, which read a few
    samples near each crossing. Slow damping biases it little (it is not fitted)."""
    t = np.asarray(t, float)
    x = np.asarray(signal, float)
    t = t - t[0]

    def residual(omega):
        basis = np.stack([np.ones_like(t), t, np.cos(omega * t), np.sin(omega * t)], axis=1)
        coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
        return float(np.sum((x - basis @ coef) ** 2))

    grid = omega_guess * np.linspace(1 - span, 1 + span, 601)
    r = np.array([residual(w) for w in grid])
    k = int(np.clip(np.argmin(r), 1, len(grid) - 2))
    # a finer grid of 101 points around the best, then the parabola through its best three
    fine = np.linspace(grid[k - 1], grid[k + 1], 101)
    rf = np.array([residual(w) for w in fine])
    j = int(np.clip(np.argmin(rf), 1, len(fine) - 2))
    return (fine[j] + _parabola_shift(*rf[j - 1:j + 2]) * (fine[1] - fine[0])) / unit


def envelope_growth_rate(t, signal, window=None) -> float:
    """Growth rate sigma (1/s) of |signal| ~ exp(sigma t): least squares on the log of the
    local extrema of |signal - mean| inside `window` = (t0, t1). Negative: decay."""
    t = np.asarray(t, float)
    x = np.asarray(signal, float)
    if window is not None:
        keep = (t >= window[0]) & (t <= window[1])
        t, x = t[keep], x[keep]
    x = x - x.mean()
    a = np.abs(x)
    # one extremum per half period: the largest |x| between sign changes
    peaks = []
    start = 0
    sign = np.sign(x)
    changes = np.nonzero(sign[1:] != sign[:-1])[0] + 1
    for end in [*changes, len(x)]:
        if end - start > 1:
            k = start + int(np.argmax(a[start:end]))
            peaks.append(k)
        start = end
    peaks = np.array(peaks[1:-1]) if len(peaks) > 2 else np.array(peaks)
    if len(peaks) < 3:
        raise ValueError("envelope_growth_rate: fewer than three extrema in the window")
    slope, _ = np.polyfit(t[peaks], np.log(a[peaks]), 1)
    return float(slope)


class FloquetFit(NamedTuple):
    """The averaged dynamics of a mode near half the heave frequency, fitted to a probe signal
    (see `floquet_fit`); rates in 1/s, detuning in rad/s."""

    drive: float  # |c|: the parametric coupling, kappa_v omega / 4 for linear sloshing
    damping: float  # -Re a: the amplitude decay rate without the drive
    detuning: float  # Im a: the mode's frequency above the carrier omega_v / 2
    growth: float  # the growing exponent, -damping + sqrt(drive^2 - detuning^2) (or -damping)


def demodulate(t, signal, omega_c: float, periods: int = 2):
    """Complex amplitude Z(t) of a signal x ~ Re(Z e^{i omega_c t}): x e^{-i omega_c t} averaged
    over `periods` whole carrier periods (which cancels the conjugate image at -2 omega_c and any
    response at the heave frequency 2 omega_c), times 2. Returns (t, Z) where the average is full."""
    t = np.asarray(t, float)
    x = np.asarray(signal, float)
    x = x - x.mean()
    dt = float(np.median(np.diff(t)))
    k = max(int(round(periods * 2 * np.pi / omega_c / dt)), 1)
    z = np.convolve(x * np.exp(-1j * omega_c * t), np.ones(k) / k, mode="valid") * 2.0
    return t[(k - 1) // 2: (k - 1) // 2 + len(z)], z


def floquet_fit(t, signal, omega_v: float, window=None, periods: int = 2) -> FloquetFit:
    """Fit the averaged (first-tongue) equation of a parametrically driven mode,
    dZ/dt = a Z + c conj(Z), to the complex amplitude Z of `signal` at omega_v / 2
    (`demodulate`), by least squares on its integrated form inside `window` = (t0, t1), each
    sample weighted by 1 / |Z|. `growth` is the fitted system's growing exponent, free of what
    biases an envelope fit: a start from rest at a displacement is half the decaying solution,
    which the envelope reads as a slower growth. a = -damping + i detuning and |c| = drive
    separate only where the record shows both solutions or the mode rotates (detuned): once Z
    is locked on the growing solution they trade against each other, and with no drive at
    exactly omega_v = 2 omega they are not determined (growth still is). First order in the
    drive: drive and detuning small against omega_v / 2."""
    tz, z = demodulate(t, signal, 0.5 * omega_v, periods)
    if window is not None:
        keep = (tz >= window[0]) & (tz <= window[1])
        tz, z = tz[keep], z[keep]
    if len(z) < 5:
        raise ValueError("floquet_fit: fewer than five demodulated samples in the window")
    # the integrated form z(t) = z(t0) + a int z + c int conj(z): a derivative would magnify the
    # ripple the average leaves (at 2 omega_c, where the amplitude grows) by omega_v / rate
    pair = np.stack([z, np.conj(z)], axis=1)
    steps = np.diff(tz)[:, None] * 0.5 * (pair[1:] + pair[:-1])
    integral = np.concatenate([np.zeros((1, 2), complex), np.cumsum(steps, axis=0)])
    w = 1.0 / np.abs(z)  # relative: the early samples, where the decaying solution still shows, count
    basis = np.concatenate([np.ones((len(z), 1)), integral], axis=1) * w[:, None]
    (_, a, c), *_ = np.linalg.lstsq(basis, z * w, rcond=None)
    drive, damping, detuning = float(abs(c)), float(-a.real), float(a.imag)
    disc = drive**2 - detuning**2
    growth = -damping + (np.sqrt(disc) if disc > 0 else 0.0)
    return FloquetFit(drive, damping, detuning, float(growth))
