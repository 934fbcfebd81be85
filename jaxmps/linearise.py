"""The step about a state: its linearisation (`spectrum`: is still water a stable state of the
discrete equations?) and a state moved by round-off (`nudged`: do two runs that part by
round-off stay together?). Both are checks of the scheme, used by the tests and benchmarks."""
from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from .compile import jit
from .neighbors import allocate
from .params import of_model
from .results import RunFailed
from .simulation import settle
from .step import stepper


def spectrum(case, settle_s: float = 2.0, columns: int = 200, fallback=None) -> dict:
    """The eigenvalues of one step of `case`'s settled still water, linearised in the fluid
    particles' positions and velocities (and the pressure rows, where the step reads the last
    pressure), with the neighbour list and surface flags held: a spectral radius above 1 is a
    growing mode of the discrete equations at rest. Float64 and a tight solve make the Jacobian
    (forward mode, `columns` tangents at a time) exact to round-off. A case that cannot settle
    is linearised about `fallback`'s settled state (a case of the same scene), and says so.

    Returns {radius, modes (those outside the unit circle: value, share of their weight on
    surface rows and near the side walls, |dr| / |du|), n, fluid, surface_count, seconds, dt,
    note}."""
    scene, model, _ = case.build_parts()
    init_fn, step_fn = stepper(model)
    note = ""
    try:
        settled = settle(model, settle_s).position
    except RunFailed as e:
        if fallback is None:
            raise
        note = f" (its settling stopped at t = {e.result.time[-1]:.3f} s: linearised about another settled state)"
        settled = settle(fallback.build_parts()[1], settle_s).position
    state = init_fn(settled)
    neighbors = allocate(model, state)
    physics = of_model(model)
    l0 = scene.l0
    nf, dim = scene.n_fluid, scene.dimension
    # a step that reads the last pressure has the pressure rows in its state (docstring)
    rows = scene.n_rows if model.solver.reads_last_pressure else 0
    for _ in range(20 if rows else 1):
        state, neighbors, diag = jit(step_fn)(state, neighbors, physics)  # pressure, flags, rebuilt list

    def step_map(x):
        r = state.position.at[:nf].set(x[: nf * dim].reshape(nf, dim))
        u = state.velocity.at[:nf].set(x[nf * dim: 2 * nf * dim].reshape(nf, dim))
        p = state.pressure.at[:rows].set(x[2 * nf * dim:])
        new, _, _ = step_fn(state._replace(position=r, velocity=u, pressure=p), neighbors, physics)
        return jnp.concatenate([new.position[:nf].ravel(), new.velocity[:nf].ravel(), new.pressure[:rows]])

    x0 = jnp.concatenate([state.position[:nf].ravel(), state.velocity[:nf].ravel(), state.pressure[:rows]])
    tangent = jit(jax.vmap(lambda v: jax.jvp(step_map, (x0,), (v,))[1]))
    eye = np.eye(x0.size)
    t0 = time.perf_counter()
    jac = np.concatenate([np.asarray(tangent(jnp.asarray(eye[i:i + columns]))) for i in range(0, x0.size, columns)]).T
    seconds = time.perf_counter() - t0
    values, vectors = np.linalg.eig(jac)
    pos = np.asarray(state.position[:nf])
    surface = np.asarray(state.surface[:nf])
    size = np.asarray(case.scene.tank[:-1])
    near_wall = ((pos[:, :-1] < 2 * l0) | (pos[:, :-1] > size - 2 * l0)).any(axis=1)
    modes = []
    for i in np.argsort(-np.abs(values)):
        if abs(values[i]) <= 1 + 1e-6:
            break
        v = vectors[:, i]
        dr = v[: nf * dim].reshape(nf, dim)
        du = v[nf * dim: 2 * nf * dim].reshape(nf, dim) * model.dt
        weight = (np.abs(dr) ** 2).sum(1) + (np.abs(du) ** 2).sum(1)
        weight /= weight.sum()
        modes.append(dict(value=values[i], surface=weight[surface].sum(), wall=weight[near_wall].sum(),
                          ratio=np.linalg.norm(dr) / max(np.linalg.norm(du), 1e-300)))
    return dict(note=note, n=x0.size, fluid=nf, surface_count=int(diag.surface_count), seconds=seconds, modes=modes,
                radius=np.abs(values).max(), dt=model.dt)


def nudged(state, scene, size=1e-14):
    """`state` with its fluid positions moved by a random `size` l0 (float64's round-off on
    positions of order 1 m is 1e-16 m): the start of a run that parts from `state`'s by round-off."""
    kick = np.random.default_rng(0).normal(size=state.position.shape) * size * scene.l0
    kick[scene.n_fluid:] = 0.0
    return state._replace(position=state.position + kick)
