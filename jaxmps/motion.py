"""Tank motion as a body force in the tank frame: g_eff(t) = g - a_tank(t).

The excitation parameters are traced fields of the run's `params.Params`, so a run can be
vmapped over them and differentiated with respect to them; which motions exist at all is static
(a `Motion`), so a scene without sway compiles no sway code. Accelerations are the exact second
time derivatives of the displacements, taken with jax.grad.

Sign and phase conventions (docs/method.md, "Tank motion"):
- heave: z_tank(t) = a_v cos(omega_v t), so g_eff,z = -g (1 - kappa_v cos(omega_v t)) with
  kappa_v = a_v omega_v^2 / g: the tank starts at its highest point, where the fluid feels the
  least gravity.
- sway (the paper's initial perturbation): x_tank(t) = a_h s(t) sin(omega_h t), with s = 1 up
  to sway_duration - taper and a quintic taper to 0 over the last `taper` (one sway period by
  default), so the sway switches off with continuous velocity and acceleration.
- history: a prescribed translation, sampled acceleration (times, (T, D)) interpolated linearly,
  held by the `Motion` as constants; `history_from_displacement` turns sampled displacements
  into accelerations.
"""
from __future__ import annotations

import dataclasses
import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class Motion:
    """Which tank motions a scene has (static). `tank_acceleration(t, params) -> (D,)` reads the
    motion fields of `params` (a `params.Params`, or anything with those fields)."""

    dimension: int
    heave: bool = False
    sway: bool = False
    sway_taper_periods: float = 1.0
    # a prescribed translation: sample times (T,) s and accelerations (T, D) m/s^2; None: none
    history_time: object = None
    history_acceleration: object = None

    @property
    def history(self) -> bool:
        return self.history_time is not None

    def __post_init__(self):
        if self.dimension not in (2, 3):
            raise ValueError(f"motion.dimension: {self.dimension!r} must be 2 or 3")

    @property
    def active(self) -> bool:
        return self.heave or self.sway or self.history

    def tank_acceleration(self, t, e):
        a = jnp.zeros(self.dimension, jnp.result_type(t))
        if self.heave:
            z = lambda s: e.heave_amplitude * jnp.cos(e.heave_omega * s)
            a = a.at[-1].add(jax.grad(jax.grad(z))(t))
        if self.sway:
            x = lambda s: e.sway_amplitude * _taper(s, e.sway_duration, self.sway_taper_periods * 2 * jnp.pi
                                                    / jnp.maximum(e.sway_omega, 1e-12)) * jnp.sin(e.sway_omega * s)
            a = a.at[0].add(jax.grad(jax.grad(x))(t))
        if self.history:
            times, acceleration = jnp.asarray(self.history_time), jnp.asarray(self.history_acceleration)
            a = a + jax.vmap(lambda col: jnp.interp(t, times, col, left=0.0, right=0.0), in_axes=1)(acceleration)
        return a


def _taper(t, duration, taper):
    """1 until duration - taper, then down to 0 at duration by the quintic smoothstep
    1 - (10 u^3 - 15 u^4 + 6 u^5), whose first and second derivatives vanish at both ends: the
    tank's displacement, velocity and acceleration are all continuous; 0 after."""
    taper = jnp.minimum(taper, duration)
    u = jnp.clip((t - (duration - taper)) / jnp.maximum(taper, 1e-12), 0.0, 1.0)
    return jnp.where(u < 1.0, 1.0 - u**3 * (10.0 - 15.0 * u + 6.0 * u * u), 0.0)


def history_from_displacement(times, displacement):
    """Accelerations (T, D) from sampled displacements (T, D) by central second differences
    on a possibly non-uniform grid (one-sided values at the ends are set to the neighbours')."""
    t = jnp.asarray(times)
    x = jnp.asarray(displacement)
    h0 = t[1:-1] - t[:-2]
    h1 = t[2:] - t[1:-1]
    acc = 2.0 * (h0[:, None] * x[2:] - (h0 + h1)[:, None] * x[1:-1] + h1[:, None] * x[:-2]) / (
        (h0 * h1 * (h0 + h1))[:, None])
    return jnp.concatenate([acc[:1], acc, acc[-1:]], axis=0)


def kappa(heave_amplitude, heave_omega, g: float = 9.81):
    """kappa_v = a_v omega_v^2 / g."""
    return heave_amplitude * heave_omega**2 / g


def heave_amplitude_for(kappa_v, heave_omega, g: float = 9.81):
    """a_v = kappa_v g / omega_v^2."""
    return kappa_v * g / heave_omega**2
