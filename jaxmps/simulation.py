"""The run loop: `lax.scan` chunks of steps under a host loop that checks, repairs and saves.

Inside a chunk a step that fails (non-finite state, pressure solve not converged, Courant bound
passed, fluid leaving the domain: `checks.py`) is not accepted: the state stays the last good
one and the cause is kept as a result code, so the host can stop with a message and keep
everything before. A neighbour-list overflow makes the host reallocate with more capacity and
rerun the chunk from its start state (jax-md truncates silently inside a scan otherwise).
"""
from __future__ import annotations

import dataclasses
import math
import time as _time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import params as pm
from .checks import OK, classify, failure_message
from .compile import jit, use_persistent_cache
from .neighbors import allocate, capacity
from .results import BatchResult, Chunk, Result, Rollout, RunFailed
from .rollout import rollout
from .step import Model, State, stepper, with_carried

BATCH_AXIS = "members"  # the vmap axis of run_batch


class Setup(NamedTuple):
    """Everything a run of a case needs, made once (`Case.build`)."""

    case: object  # the case it was built from
    scene: object
    model: Model
    probes: tuple
    params: pm.Params  # the case's values, in the solver's precision
    start: State  # the state at t = 0 (settled, with the initial wave, where the case asks)


def _select(pred, new, old):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), new, old)


def chunk_scan(step_fn, model, probes, chunk_steps):
    """The chunk: `chunk_steps` steps in one scan, each accepted only while every check passes
    and the step is before `stop_step`; a failed step's code and an overflow are kept."""
    def chunk(state, neighbors, params, stop_step):
        def body(carry, _):
            state, neighbors, code, overflow = carry
            new, new_nbrs, diag = step_fn(state, neighbors, params)
            active = (code == OK) & ~overflow & (state.step < stop_step)
            step_overflow = new_nbrs.did_buffer_overflow != 0
            bad = classify(diag, model)
            accept = active & ~step_overflow & (bad == OK)
            state = _select(accept, new, state)
            neighbors = _select(accept, new_nbrs, neighbors)
            code = jnp.where(active & ~step_overflow, bad, code)
            overflow = overflow | (active & step_overflow)
            readings = {p.name: p.reading(new) for p in probes}
            return (state, neighbors, code, overflow), (diag, readings, new.time, accept, active)

        init = (state, neighbors, jnp.int32(OK), jnp.asarray(False))
        (state, neighbors, code, overflow), out = jax.lax.scan(body, init, None, length=chunk_steps)
        return state, neighbors, code, overflow, out
    return chunk


class Simulation:
    """A compiled scene: `Simulation(case)` (or `Simulation(case.build())`) runs a case with its
    probes, chunk length, start and parameters, and `probes` may then name a subset of the
    case's probes; `Simulation(model, chunk_steps, probes)` runs a model made by hand.

    `rollout(params, n_steps)` is one pure function of the parameter pytree, for `jax.grad`,
    `jax.jvp`, `jax.vmap` and `jax.jit`; `run` advances in checked, saved chunks (the CLI's way)
    and `run_batch` runs vmapped members the same way; `chunk` is the jitted scan of
    `chunk_steps` steps."""

    def __init__(self, setup, chunk_steps: int | None = None, probes=None):
        setup = setup.build() if hasattr(setup, "build") else setup  # a case builds its set-up
        self.setup = setup if isinstance(setup, Setup) else None
        if self.setup is not None:
            model = setup.model
            chunk_steps = setup.case.time.chunk_steps if chunk_steps is None else chunk_steps
            probes = setup.probes if probes is None else _named(probes, setup)
        else:
            model = setup
        chunk_steps = 100 if chunk_steps is None else chunk_steps
        if not (isinstance(chunk_steps, int) and chunk_steps >= 1):
            raise ValueError(f"chunk_steps: {chunk_steps!r} must be an integer >= 1")
        use_persistent_cache()  # compiled chunks are kept between runs (jaxmps.compile)
        self.model, self.chunk_steps, self.probes = model, chunk_steps, tuple(() if probes is None else probes)
        names = [p.name for p in self.probes]
        if len(set(names)) != len(names):
            raise ValueError(f"probes: names must be unique, got {names}")
        self.init_fn, self.step_fn = stepper(model)
        ynn = model.solver.compile.cpu_ynn_fusions
        scan = chunk_scan(self.step_fn, model, self.probes, chunk_steps)
        self.chunk = jit(scan, ynn_fusions=ynn)
        # the batch's step: the same, with the rebuild decision taken once for all members
        batch_chunk = chunk_scan(stepper(model, BATCH_AXIS)[1], model, self.probes, chunk_steps)
        self.batch_chunk = jit(jax.vmap(batch_chunk, axis_name=BATCH_AXIS), ynn_fusions=ynn)
        # a batch of one runs the single-member program: the same arithmetic as a separate run,
        # without the batch dimension that vmap gives every gather (benchmarks/results/batch_gather.md)
        first = lambda tree: jax.tree_util.tree_map(lambda a: a[0], tree)
        self.one_member_chunk = jit(lambda *a: jax.tree_util.tree_map(lambda x: x[None], scan(*map(first, a))),
                                    ynn_fusions=ynn)
        self._start = None if self.setup is None else self.setup.start
        self._rollout_neighbors = None  # a neighbour list with head-room for rollouts, made once

    @property
    def case(self):
        return None if self.setup is None else self.setup.case

    def params(self) -> pm.Params:
        """The parameter pytree of the case, or of the model's fluid and gravity (no motion)."""
        if self.setup is not None:
            return self.setup.params
        return pm.of_model(self.model)

    def initial_state(self) -> State:
        """The state at t = 0: the case's (settled and with its initial wave, if it asks), else
        the lattice at rest."""
        if self._start is None:
            with jax.ensure_compile_time_eval():  # concrete even when first asked for inside a trace
                self._start = self.init_fn()
        return self._start

    def rollout(self, params, n_steps: int, *, state: State | None = None, checkpoint_every: int | None = None,
                segment_steps: int | None = None) -> Rollout:
        """`n_steps` steps from `state` (default `initial_state()`) as one pure function of
        `params`: `rollout.rollout` with this scene's step, probes and a neighbour list with
        head-room; `Rollout.ok` says whether every step would have passed the run's checks."""
        if self._rollout_neighbors is None:
            # head-room for the particles' motion over a rollout, where no host can reallocate
            with jax.ensure_compile_time_eval():
                self._rollout_neighbors = allocate(self.model, self.initial_state(), headroom=64)
        start = with_carried(self.model, self.initial_state() if state is None else state)
        final, readings, diags, overflow = rollout(
            self.step_fn, self.probes, start, self._rollout_neighbors, pm.as_arrays(params, self.model.solver.dtype),
            n_steps, checkpoint_every=checkpoint_every, segment_steps=segment_steps)
        return Rollout(readings, final, diags, (overflow == 0) & jnp.all(classify(diags, self.model) == OK))

    def run(self, t_end: float | None = None, *, n_steps: int | None = None, state: State | None = None,
            params=None, on_chunk: Callable | None = None, throw: bool = False, neighbors=None) -> Result:
        """Advance to `t_end` (or by `n_steps`) from `state` (default `initial_state()`) with
        `params` (default `params()`). `on_chunk(Chunk)` is called after each completed chunk
        (saving, progress; an exception raised there stops the run after that chunk). With
        `throw` a failure raises RunFailed."""
        state = with_carried(self.model, self.initial_state() if state is None else state)
        params = pm.as_arrays(self.params() if params is None else params, self.model.solver.dtype)
        total = _total(self.model, t_end, n_steps, int(state.step))
        nbrs = allocate(self.model, state) if neighbors is None else neighbors
        out = advance(self, self.chunk, state, nbrs, params, total, on_chunk, batch=None)
        result = Result(out["state"], out["diagnostics"][0], out["time"][0], int(out["status"][0]),
                        out["message"][0], out["reallocations"], out["wall"],
                        {k: v[0] for k, v in out["probes"].items()}, out["neighbors"])
        if result.status != OK and throw:
            raise RunFailed(result)
        return result

    def run_batch(self, params, t_end: float | None = None, *, n_steps: int | None = None,
                  state: State | None = None, on_chunk: Callable | None = None, sharding=None) -> BatchResult:
        """Run B members of this scene as one compiled program (`jax.vmap` over `params`, whose
        every leaf has the batch as its leading axis: `sweep.members`); `state` is one state for
        all members (default: the lattice) or a batched one. The neighbour capacity is the worst
        member's, shared, and an overflow in any member reruns the chunk for all. A member that
        fails stops at its last good state with its reason while the others go on: no
        exception. `sharding` (a `jax.sharding.Sharding` of the batch axis) places the members
        across devices; results do not depend on it."""
        params = pm.as_arrays(params, self.model.solver.dtype)
        b = int(params.density.shape[0])
        state = with_carried(self.model, self.init_fn() if state is None else state)
        if np.ndim(state.step) == 0:
            state = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (b, *jnp.shape(a))), state)
        total = _total(self.model, t_end, n_steps, int(np.max(np.asarray(state.step))))
        put = (lambda tree: jax.device_put(tree, sharding)) if sharding is not None else (lambda tree: tree)
        chunk_fn = self.one_member_chunk if b == 1 else self.batch_chunk
        out = advance(self, chunk_fn, put(state), put(allocate(self.model, state)), put(params), total, on_chunk,
                      batch=b, put=put)
        return BatchResult(out["state"], out["diagnostics"], out["time"], np.asarray(out["status"]),
                           list(out["message"]), out["reallocations"], out["wall"], out["probes"], out["steps"])


def _named(probes, setup):
    """Probes given by name: those of the case's set-up."""
    if not all(isinstance(p, str) for p in probes):
        return probes
    known = {p.name: p for p in setup.probes}
    unknown = [p for p in probes if p not in known]
    if unknown:
        raise ValueError(f"probes: {unknown} are not probes of case {setup.case.name!r} (it has {sorted(known)})")
    return [known[p] for p in probes]


def _total(model, t_end, n_steps, start):
    if n_steps is None:
        if t_end is None:
            raise ValueError("run: give t_end or n_steps")
        return int(math.ceil(t_end / model.dt - 1e-9))
    return start + int(n_steps)


def advance(sim, chunk_fn, state, nbrs, params, total, on_chunk, batch, put=lambda tree: tree):
    """The host loop shared by `run` (batch None) and `run_batch`: chunks until every member
    reached `total` or failed; overflow repair; per-member bookkeeping on leading axes."""
    model = sim.model
    b = 1 if batch is None else batch
    lead = (lambda a: np.asarray(a)[None]) if batch is None else np.asarray
    status = np.full(b, OK)
    message = ["completed"] * b
    diags, times, probe_chunks, accepts = [], [], [], []
    extra, reallocations = 0, 0
    t0 = _time.perf_counter()
    while True:
        steps = lead(state.step)
        running = (status == OK) & (steps < total)
        if not running.any():
            break
        stop_each = np.where(running, np.minimum(steps + sim.chunk_steps, total), steps).astype(np.int32)
        stop = jnp.int32(stop_each[0]) if batch is None else jnp.asarray(stop_each)
        new_state, new_nbrs, code, overflow, (diag, readings, tt, accept, active) = chunk_fn(state, nbrs, params, stop)
        if bool(np.any(np.asarray(overflow))):
            extra += max(8, capacity(nbrs) // 2)
            reallocations += 1
            nbrs = put(allocate(model, state, headroom=extra))
            continue  # rerun the chunk from its start state with the larger list(s)
        accept, active = lead(accept), lead(active)  # (B, chunk_steps)
        d = jax.tree_util.tree_map(lead, diag)
        diags.append(d)
        accepts.append(accept)
        probe_chunks.append({k: lead(v) for k, v in readings.items()})
        times.append(lead(tt))
        state, nbrs = new_state, new_nbrs
        code = lead(code)
        if on_chunk is not None:
            sel = lambda a: a[0][accept[0]] if batch is None else a
            on_chunk(Chunk(state, nbrs, jax.tree_util.tree_map(sel, d), {k: sel(v) for k, v in probe_chunks[-1].items()},
                           sel(times[-1]), None if batch is None else accept))
        for m in np.nonzero((code != OK) & (status == OK))[0]:
            status[m] = int(code[m])
            fail = int(np.argmax(active[m] & ~accept[m]))
            values = {k: float(v[m, fail]) for k, v in d._asdict().items()}
            message[m] = failure_message(int(code[m]), int(lead(state.step)[m]) + 1, model.dt, values,
                                         float(lead(state.time)[m]), model.solver)
    escaped = lead(jnp.sum(state.escaped, axis=-1))
    for m in range(b):
        if escaped[m]:
            allowed = model.solver.checks.max_escaped * model.scene.n_fluid
            message[m] += (f"; {int(escaped[m])} fluid particle(s) left the domain and were frozen out of the "
                           f"flow (solver.checks.max_escaped allows {allowed:.0f})")
    wall = _time.perf_counter() - t0
    mask = np.concatenate(accepts, axis=1) if accepts else np.zeros((b, 0), bool)
    keep = [mask[m] for m in range(b)]

    def per_member(chunks):
        full = np.concatenate(chunks, axis=1) if chunks else np.zeros((b, 0))
        return [full[m][keep[m]] for m in range(b)]

    names = diags[0]._fields if diags else ()
    merged = [dict(zip(names, vals)) for vals in zip(*(per_member([getattr(c, n) for c in diags]) for n in names))] \
        if diags else [{} for _ in range(b)]
    probes = {p.name: per_member([c[p.name] for c in probe_chunks]) for p in sim.probes}
    return {"state": state, "neighbors": nbrs, "diagnostics": merged, "time": per_member(times),
            "status": status, "message": message, "reallocations": reallocations, "wall": wall,
            "probes": probes, "steps": mask.sum(axis=1)}


class Settled(NamedTuple):
    """A settled start (`settle`): positions, and the last pressure (None: not settled)."""

    position: np.ndarray
    pressure: np.ndarray | None


def settle(model: Model, duration: float, relaxation: float = 0.02, chunk_steps: int = 100) -> Settled:
    """Relax the scene's lattice start to hydrostatic equilibrium: run `duration` seconds with
    a fraction `relaxation` of the fluid velocity removed each step, no tank motion. A lattice
    start sinks by a fraction of a spacing as it settles and releases potential energy of the
    order of a small wave's energy (docs/method-choices.md); settling first keeps that out of the
    wave. Returns the settled positions and pressure: a run that starts from the positions alone
    starts its last pressure at zero, which the stable scheme's surface rows read."""
    if duration <= 0:
        return Settled(model.scene.position, None)
    relaxed = dataclasses.replace(model, relaxation=float(relaxation), tank_acceleration=None)
    result = Simulation(relaxed, chunk_steps).run(t_end=duration, throw=True)
    return Settled(np.asarray(result.state.position), np.asarray(result.state.pressure))
