"""How long a window's exact gradient stays informative: the growth of a position tangent
along the scene's trajectory (a finite-time Lyapunov exponent of the particle dynamics), and the
horizon over which it reaches e^10 (docs/calibration.md has the measured values)."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .case import Case
from .compile import jit
from .neighbors import allocate
from .step import stepper

HORIZON_GROWTH = 10.0  # a window's gradient is informative while the tangent grows less than e^10


def gradient_horizon(case: Case, n_steps: int = 80) -> tuple[float, float]:
    """(lambda, steps): the scene's measured tangent growth per step (`tangent_growth`, the mean
    over the second half of `n_steps`, as docs/calibration.md measures it) and the window over which it reaches e^10, the horizon
    of an informative exact gradient (inf where the tangent does not grow)."""
    lam = float(np.mean(tangent_growth(case, n_steps)[n_steps // 2:]))
    return lam, (HORIZON_GROWTH / lam if lam > 0 else math.inf)


def horizon_note(n_steps: int, lam: float, horizon: float) -> str:
    """What a window of `n_steps` is against a measured gradient horizon."""
    if math.isinf(horizon):
        return (f"this scene's position tangent does not grow (tangent growth {lam:.3f} per step): the exact "
                f"gradient over the window's {n_steps} steps stays informative")
    if n_steps <= horizon:
        return (f"the window's {n_steps} steps are within this scene's gradient horizon of about {horizon:.0f} steps "
                f"(tangent growth {lam:.3f} per step)")
    return (f"the window's {n_steps} steps are longer than this scene's gradient horizon of about {horizon:.0f} steps "
            f"(a position tangent grows by e^{lam:.3f} per step, e^{HORIZON_GROWTH:g} over {horizon:.0f}); past it "
            f"the exact gradient follows particle-scale sensitivity, not the loss: consider "
            f"continuation=(0.5,) (--continuation 0.5: a shorter window's fit first, which starts this one near "
            f"its minimum), segment_steps={max(1, int(horizon // 2))} (--segment-steps) or a shorter window")


def tangent_growth(case: Case, n_steps: int = 80, seed: int = 0) -> np.ndarray:
    """The per-step log growth of a random position tangent carried along the case's trajectory
    by forward-mode differentiation of the step (renormalised each step): a finite-time Lyapunov
    exponent of the discrete particle dynamics. Its mean lambda over the later steps sets how
    long a window's exact gradient stays informative: over k steps, particle-scale sensitivity
    is amplified by about e^(lambda k) (docs/calibration.md has lambda for the shipped scenes).
    Norm: |dr| / l0 and |du| dt / l0 together. Returns (n_steps,) log growth factors."""
    setup = case.build()
    scene, model, state, params = setup.scene, setup.model, setup.start, setup.params
    _, step_fn = stepper(model)
    neighbors = allocate(model, state, headroom=64)
    l0, dt = scene.l0, case.time.dt

    # a step that reads the last pressure (Solver.reads_last_pressure) carries the pressure's
    # tangent as well; the norm stays that of the particles
    def advance(state, neighbors, tangent):
        def f(r, u, p):
            new, _, _ = step_fn(state._replace(position=r, velocity=u, pressure=p), neighbors, params)
            return new.position, new.velocity, new.pressure
        new, nb, _ = step_fn(state, neighbors, params)
        _, t = jax.jvp(f, (state.position, state.velocity, state.pressure), tangent)
        if not model.solver.reads_last_pressure:
            t = (t[0], t[1], jnp.zeros_like(t[2]))
        norm = jnp.sqrt(jnp.sum(t[0] ** 2) / l0**2 + jnp.sum(t[1] ** 2) * (dt / l0) ** 2)
        return new, nb, tuple(x / norm for x in t), jnp.log(norm)

    advance = jit(advance, ynn_fusions=model.solver.compile.cpu_ynn_fusions)
    r = jax.random.normal(jax.random.PRNGKey(seed), state.position.shape, state.position.dtype)
    r = r.at[scene.n_fluid:].set(0.0)
    tangent = (r / (jnp.sqrt(jnp.sum(r**2)) / l0), jnp.zeros_like(state.velocity), jnp.zeros_like(state.pressure))
    logs = []
    for _ in range(n_steps):
        state, neighbors, tangent, g = advance(state, neighbors, tangent)
        logs.append(float(g))
    return np.asarray(logs)
