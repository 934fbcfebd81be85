"""Linear theory for sloshing and parametric (Faraday) resonance in a rectangular tank.

- Natural frequencies (eq. 18): omega = sqrt(g k tanh(k h)), k = n pi / B in 2D (or the (n, 0)
  modes of a square tank), k = pi sqrt((m/B)^2 + (n/L)^2) for the (m, n) mode of a B x L tank.
- Heave z = a_v cos(omega_v t) makes each mode a damped Mathieu oscillator,
  eta'' + 2 delta eta' + omega_n^2 (1 - kappa_v cos(omega_v t)) eta = 0, kappa_v = a_v omega_v^2 / g.
  In Mathieu form (tau = omega_v t / 2): x'' + (a - 2 q cos 2 tau) x = 0 with
  a = 4 omega_n^2 / omega_v^2 and q = a kappa_v / 2. For small q the first (subharmonic) tongue
  is |a - 1| < q and the growth rate is sigma = (omega_v / 4) sqrt(q^2 - (a - 1)^2) - delta
  (Benjamin & Ursell 1954; at omega_v = 2 omega_n it is kappa_v omega_n / 4 - delta).
- Viscous damping delta of a 2D standing wave: the potential flow's dissipation in the bulk
  plus the Stokes layers on the bottom and the side walls, over twice its energy.
"""
from __future__ import annotations

import math

import numpy as np

G = 9.81


def omega_n(n: int, B: float, h: float, g: float = G) -> float:
    """Natural frequency of 2D mode n (n half-wavelengths across the width B)."""
    k = n * math.pi / B
    return math.sqrt(g * k * math.tanh(k * h))


def omega_mn(m: int, n: int, B: float, L: float, h: float, g: float = G) -> float:
    """Natural frequency of the (m, n) mode of a B x L rectangular tank."""
    k = math.pi * math.hypot(m / B, n / L)
    return math.sqrt(g * k * math.tanh(k * h))


def viscous_damping(n: int, B: float, h: float, nu: float, g: float = G) -> float:
    """Amplitude decay rate delta (1/s) of 2D mode n of a tank of width B and depth h with no-slip
    bottom and side walls, fluid of kinematic viscosity nu: the dissipation of the potential flow
    eta = A cos(k x) cos(omega t), bulk 2 nu k^2 (Lamb, art. 348), and of the Stokes layers where
    it slides along a wall, rho sqrt(nu omega / 2) |U|^2 / 2 per unit area (U the slip velocity's
    amplitude), bottom and both side walls, over twice the wave energy rho g A^2 B / 4. For
    boundary layers thin against the depth (sqrt(2 nu / omega) << h). It is the physical
    damping: a particle spacing far above the layer's thickness does not resolve it, and a
    solver's damping there is its own (more or less than this)."""
    k = n * math.pi / B
    w = omega_n(n, B, h, g)
    s2 = math.sinh(k * h) ** 2
    # integrals of |U|^2 / (A omega)^2: bottom sin^2(kx) / sinh^2(kh) over B; each side wall
    # sinh^2(kz) / sinh^2(kh) over the depth
    bottom = 0.5 * B / s2
    walls = 2.0 * (math.sinh(2 * k * h) / (4 * k) - 0.5 * h) / s2
    layers = 0.5 * math.sqrt(0.5 * nu * w) * w**2 * (bottom + walls) / (0.5 * g * B)
    return 2.0 * nu * k * k + layers


def kappa_from_amplitude(a_v: float, omega_v: float, g: float = G) -> float:
    return a_v * omega_v**2 / g


def amplitude_from_kappa(kappa_v: float, omega_v: float, g: float = G) -> float:
    return kappa_v * g / omega_v**2


def growth_rate(omega_v: float, omega: float, kappa_v: float, damping: float = 0.0) -> float:
    """First-tongue growth rate (1/s) of a mode of frequency `omega` under heave at `omega_v`;
    `damping` is the linear amplitude decay rate delta (1/s). Negative: the mode decays."""
    a = 4.0 * omega**2 / omega_v**2
    q = 0.5 * a * kappa_v
    disc = q * q - (a - 1.0) ** 2
    return 0.25 * omega_v * math.sqrt(max(disc, 0.0)) - damping if disc > 0 else -damping


def first_tongue(omega: float, kappa_v: float, damping: float = 0.0):
    """(omega_v low, omega_v high) where the mode grows, or None when damping closes the tongue."""
    if growth_rate(2.0 * omega, omega, kappa_v, damping) <= 0:
        return None

    def edge(lo, hi):  # growth changes sign between lo and hi
        f = lambda w: growth_rate(w, omega, kappa_v, damping)
        flo = f(lo)
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if (f(mid) > 0) == (flo > 0):
                lo, flo = mid, f(mid)
            else:
                hi = mid
        return 0.5 * (lo + hi)

    centre = 2.0 * omega
    return edge(centre, centre * 0.3), edge(centre, centre * 3.0)


def damped_mathieu(omega_v: float, omega: float, kappa_v: float, damping: float, start, dt: float,
                   n_steps: int) -> np.ndarray:
    """States (n_steps + 1, 2) of x'' + 2 delta x' + omega^2 (1 - kappa_v cos(omega_v t)) x = 0
    (the heaved mode with amplitude damping delta) from `start` = (x, x') at t = 0, by RK4 at dt."""
    def rhs(t, y):
        return np.array([y[1], -2.0 * damping * y[1] - omega**2 * (1.0 - kappa_v * math.cos(omega_v * t)) * y[0]])

    out = np.empty((n_steps + 1, 2))
    y = out[0] = np.asarray(start, float)
    for i in range(n_steps):
        t = i * dt
        k1 = rhs(t, y)
        k2 = rhs(t + dt / 2, y + dt / 2 * k1)
        k3 = rhs(t + dt / 2, y + dt / 2 * k2)
        k4 = rhs(t + dt, y + dt * k3)
        y = out[i + 1] = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return out


def mathieu_floquet_rate(omega_v: float, omega: float, kappa_v: float, damping: float = 0.0,
                         steps: int = 4000) -> float:
    """Largest Floquet growth rate (1/s) of the damped Mathieu oscillator, from its monodromy
    matrix by RK4 over one forcing period: an independent check of `growth_rate`."""
    T = 2.0 * math.pi / omega_v
    monodromy = np.stack([damped_mathieu(omega_v, omega, kappa_v, damping, y0, T / steps, steps)[-1]
                          for y0 in ((1.0, 0.0), (0.0, 1.0))], axis=1)
    return math.log(np.abs(np.linalg.eigvals(monodromy)).max()) / T
