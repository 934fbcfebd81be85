"""The run loop: `lax.scan` chunks of steps under a host loop that checks, repairs and saves.

Inside a chunk a step that fails (non-finite state, pressure solve not converged, Courant bound
passed, fluid leaving the domain) is not accepted: the state stays the last good one and the
cause is kept as a result code, so the host can stop with a message and keep everything before.
A neighbour-list overflow makes the host reallocate with more capacity and rerun the chunk from
its start state (jax-md truncates silently inside a scan otherwise).
"""
from __future__ import annotations

import dataclasses
import math
import time as _time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .neighbors import NeighborBuilder, capacity
from .step import Diagnostics, Model, State, stepper

OK, NONFINITE, CG_FAILED, COURANT, ESCAPED = 0, 1, 2, 3, 4
CAUSES = {
    NONFINITE: "the state went non-finite (NaN or inf in position, velocity or pressure)",
    CG_FAILED: "the pressure solve did not converge",
    COURANT: "the Courant number passed its bound",
    ESCAPED: "a fluid particle left the domain",
}


class RunFailed(RuntimeError):
    def __init__(self, result):
        super().__init__(result.message)
        self.result = result


@dataclasses.dataclass
class Result:
    state: State  # the last good state
    diagnostics: dict  # name -> np.ndarray over accepted steps
    time: np.ndarray  # (T,) time after each accepted step
    status: int  # OK or a failure code
    message: str
    neighbor_reallocations: int = 0
    wall_seconds: float = 0.0
    probes: dict = dataclasses.field(default_factory=dict)  # name -> (T,) readings
    neighbors: object = None  # the neighbour list at the end, to continue without reallocating

    @property
    def ok(self) -> bool:
        return self.status == OK


class Chunk(NamedTuple):
    """What `on_chunk` receives after each completed chunk (accepted steps only)."""

    state: State  # the state at the chunk's end (the last good one if it stopped)
    neighbors: object  # the neighbour list that goes with it (saved for a bit-exact resume)
    diagnostics: Diagnostics  # (steps,) arrays
    probes: dict  # name -> (steps,) readings
    time: np.ndarray  # (steps,)


def _select(pred, new, old):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), new, old)


class Simulation:
    """A compiled scene: `run` advances it; `chunk` is the jitted scan of `chunk_steps` steps."""

    def __init__(self, model: Model, chunk_steps: int = 100, probes=()):
        if not (isinstance(chunk_steps, int) and chunk_steps >= 1):
            raise ValueError(f"chunk_steps: {chunk_steps!r} must be an integer >= 1")
        self.model = model
        self.chunk_steps = chunk_steps
        self.probes = tuple(probes)
        names = [p.name for p in self.probes]
        if len(set(names)) != len(names):
            raise ValueError(f"probes: names must be unique, got {names}")
        self.builder = NeighborBuilder.for_scene(model.scene, model.solver)
        self.init_fn, self.step_fn = stepper(model, self.builder)
        self.chunk = jax.jit(self._chunk)

    def classify(self, diag: Diagnostics):
        s = self.model.solver
        code = jnp.int32(OK)
        # checked from least to most severe so that the most severe cause wins
        code = jnp.where(diag.cg_residual > s.cg_tol, CG_FAILED, code)
        code = jnp.where(diag.courant > s.courant_max, COURANT, code)
        code = jnp.where(~diag.inside, ESCAPED, code)
        code = jnp.where(~diag.finite, NONFINITE, code)
        return code

    def _chunk(self, state, neighbors, physics, excitation, stop_step):
        def body(carry, _):
            state, neighbors, code, overflow = carry
            new, new_nbrs, diag = self.step_fn(state, neighbors, physics, excitation)
            active = (code == OK) & ~overflow & (state.step < stop_step)
            step_overflow = new_nbrs.did_buffer_overflow != 0
            bad = self.classify(diag)
            accept = active & ~step_overflow & (bad == OK)
            state = _select(accept, new, state)
            neighbors = _select(accept, new_nbrs, neighbors)
            code = jnp.where(active & ~step_overflow, bad, code)
            overflow = overflow | (active & step_overflow)
            readings = {p.name: p.reading(new) for p in self.probes}
            return (state, neighbors, code, overflow), (diag, readings, new.time, accept, active)

        init = (state, neighbors, jnp.int32(OK), jnp.asarray(False))
        (state, neighbors, code, overflow), out = jax.lax.scan(body, init, None, length=self.chunk_steps)
        return state, neighbors, code, overflow, out

    def run(self, t_end: float | None = None, *, n_steps: int | None = None, state: State | None = None,
            physics=None, excitation=None, on_chunk: Callable | None = None,
            throw: bool = False, neighbors=None) -> Result:
        """Advance to `t_end` (or by `n_steps`). `on_chunk(Chunk)` is called after each completed
        chunk (saving, progress; an exception raised there stops the run after that chunk).
        With `throw` a failure raises RunFailed."""
        model = self.model
        dt = model.dt
        state = self.init_fn() if state is None else state
        physics = model.physics() if physics is None else physics
        start = int(state.step)
        if n_steps is None:
            if t_end is None:
                raise ValueError("run: give t_end or n_steps")
            total = int(math.ceil(t_end / dt - 1e-9))
        else:
            total = start + int(n_steps)
        nbrs = self.builder.allocate(state.position) if neighbors is None else neighbors
        extra, reallocations = 0, 0
        diags, times, probe_chunks = [], [], []
        status, message = OK, "completed"
        t0 = _time.perf_counter()
        while int(state.step) < total:
            stop = jnp.int32(min(int(state.step) + self.chunk_steps, total))
            new_state, new_nbrs, code, overflow, (diag, readings, tt, accept, active) = self.chunk(
                state, nbrs, physics, excitation, stop)
            if bool(overflow):
                k = capacity(nbrs)
                extra += max(8, k // 2)
                reallocations += 1
                nbrs = self.builder.allocate(state.position, extra_capacity=extra)
                continue  # rerun the chunk from its start state with the larger list
            accept = np.asarray(accept)
            d = jax.tree_util.tree_map(np.asarray, diag)
            diags.append(jax.tree_util.tree_map(lambda a: a[accept], d))
            probe_chunks.append({k: np.asarray(v)[accept] for k, v in readings.items()})
            times.append(np.asarray(tt)[accept])
            state, nbrs = new_state, new_nbrs
            code = int(code)
            if on_chunk is not None:
                on_chunk(Chunk(state, nbrs, diags[-1], probe_chunks[-1], times[-1]))
            if code != OK:
                status = code
                fail = int(np.argmax(np.asarray(active) & ~accept))
                values = {k: float(v[fail]) for k, v in d._asdict().items()}
                step_no = int(state.step) + 1
                message = (f"stopped at step {step_no} (t = {step_no * dt:.6g} s): {CAUSES[code]}; "
                           f"max speed {values['max_speed']:.4g} m/s, Courant {values['courant']:.3g} "
                           f"(bound {model.solver.courant_max}), CG {int(values['cg_iterations'])} iterations "
                           f"to residual {values['cg_residual']:.3g} (tol {model.solver.cg_tol}); "
                           f"the last good state is t = {float(state.time):.6g} s")
                break
        wall = _time.perf_counter() - t0
        names = Diagnostics._fields
        merged = {n: np.concatenate([getattr(d, n) for d in diags]) if diags else np.zeros(0) for n in names}
        probes = {p.name: np.concatenate([c[p.name] for c in probe_chunks]) if probe_chunks else np.zeros(0)
                  for p in self.probes}
        result = Result(state, merged, np.concatenate(times) if times else np.zeros(0), status, message,
                        reallocations, wall, probes, nbrs)
        if status != OK and throw:
            raise RunFailed(result)
        return result


def settle(model: Model, duration: float, relaxation: float = 0.02, chunk_steps: int = 100):
    """Relax the scene's lattice start to hydrostatic equilibrium: run `duration` seconds with
    a fraction `relaxation` of the fluid velocity removed each step, no tank motion. A lattice
    start sinks by a fraction of a spacing as it settles and releases potential energy of the
    order of a small wave's energy (measured in the 2D tank: the kinetic energy rose from 0.61 to
    1.76 J/m in the first 0.1 s of a 1 cm mode-1 wave started on the lattice, whose own energy is
    about 0.25 J/m); settling first keeps that out of the wave. Returns the settled positions."""
    if duration <= 0:
        return model.scene.position
    relaxed = dataclasses.replace(model, relaxation=float(relaxation), tank_acceleration=None)
    result = Simulation(relaxed, chunk_steps).run(t_end=duration, throw=True)
    return np.asarray(result.state.position)
