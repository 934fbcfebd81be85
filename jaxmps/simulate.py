"""The run loop: `lax.scan` chunks of steps under a host loop that checks, repairs and saves.

Inside a chunk a step that fails (non-finite state, pressure solve not converged, Courant bound
passed, fluid leaving the domain) is not accepted: the state stays the last good one and the
cause is kept as a result code, so the host can stop with a message and keep everything before.
A neighbour-list overflow makes the host reallocate with more capacity and rerun the chunk from
its start state (jax-md truncates silently inside a scan otherwise).
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time as _time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .compile import jit, use_persistent_cache
from .neighbors import NeighborBuilder, capacity
from .step import Diagnostics, Model, State, stepper, with_carried

OK, NONFINITE, CG_FAILED, COURANT, ESCAPED = 0, 1, 2, 3, 4
BATCH_AXIS = "members"  # the vmap axis of run_batch
CAUSES = {
    NONFINITE: "the state went non-finite (NaN or inf in position, velocity or pressure)",
    CG_FAILED: "the pressure solve did not converge",
    COURANT: "the Courant number passed its bound",
    ESCAPED: "more fluid particles left the domain than solver.max_escaped allows (they are frozen and "
             "taken out of the flow; a run that loses this much fluid no longer conserves it)",
}


def _solve_hint(solver, iterations: int) -> str:
    """What to change when a pressure solve stopped above cg_tol: a solve that ended before
    cg_maxiter stopped at the working precision's floor (the float32 rounding of the solution
    leaves a residual that grows with the system's size: benchmarks/results/float32_floor.md),
    which more iterations cannot pass."""
    if iterations >= solver.cg_maxiter:
        return f"; CG used all of solver.cg_maxiter = {solver.cg_maxiter}"
    if solver.precision == "float32" and solver.residual_precision == "working":
        return ("; CG stopped at float32's floor for this system (it grows with the particle count): "
                "solver.residual_precision = \"float64\" reaches any cg_tol with float32 iterations, "
                "or loosen solver.cg_tol")
    return "; CG stopped at the working precision's floor for this system: loosen solver.cg_tol"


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
    # batches (run_batch): the fields above are (B, chunk_steps), and this (B, chunk_steps) mask
    # says which steps each member accepted; None for a single run (already filtered)
    accepted: np.ndarray | None = None
    # a sweep run in batches (jaxmps.sweep): which of the sweep's members this batch is
    members: slice | None = None


def _select(pred, new, old):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), new, old)


class Rollout(NamedTuple):
    """What `Simulation.rollout` returns: arrays only, so jax transforms take it as it is."""

    probes: dict  # name -> (n_steps,) readings after each step
    state: State  # the state after the last step
    diagnostics: Diagnostics  # (n_steps,) per-step figures
    # False when a step failed a check of the run loop (non-finite, pressure solve, Courant,
    # escaped fluid) or the neighbour list overflowed: then the readings are not to be trusted
    ok: jnp.ndarray


class Simulation:
    """A compiled scene. `Simulation(case)` builds itself from a case (its probes, chunk length,
    initial state and parameters; `probes` may then name a subset of the case's probes);
    `Simulation(model, chunk_steps, probes)` from parts.

    `rollout(params, n_steps)` is one pure function of the parameter pytree, for `jax.grad`,
    `jax.jvp`, `jax.vmap` and `jax.jit`; `run` advances in checked, saved chunks (the CLI's way)
    and `run_batch` runs vmapped members the same way; `chunk` is the jitted scan of
    `chunk_steps` steps."""

    def __init__(self, model, chunk_steps: int | None = None, probes=None):
        from .cases import Case
        self.case = model if isinstance(model, Case) else None
        self._excitation = None
        if self.case is not None:
            scene, model, case_probes, self._excitation = self.case.build()
            chunk_steps = self.case.time.chunk_steps if chunk_steps is None else chunk_steps
            if probes is not None and all(isinstance(p, str) for p in probes):  # names of the case's probes
                known = {p.name: p for p in case_probes}
                unknown = [p for p in probes if p not in known]
                if unknown:
                    raise ValueError(f"probes: {unknown} are not probes of case {self.case.name!r} "
                                     f"(it has {sorted(known)})")
                probes = [known[p] for p in probes]
            probes = case_probes if probes is None else probes
        chunk_steps = 100 if chunk_steps is None else chunk_steps
        probes = () if probes is None else probes
        if not (isinstance(chunk_steps, int) and chunk_steps >= 1):
            raise ValueError(f"chunk_steps: {chunk_steps!r} must be an integer >= 1")
        use_persistent_cache()  # compiled chunks are kept between runs (jaxmps.compile)
        self.model = model
        self.chunk_steps = chunk_steps
        self.probes = tuple(probes)
        names = [p.name for p in self.probes]
        if len(set(names)) != len(names):
            raise ValueError(f"probes: names must be unique, got {names}")
        self.builder = NeighborBuilder.for_scene(model.scene, model.solver)
        self.init_fn, self.step_fn = stepper(model, self.builder)
        # the batch's step: the same, with the rebuild decision taken once for all members
        self._batch_step_fn = stepper(model, dataclasses.replace(self.builder, batch_axis=BATCH_AXIS))[1]
        self._ynn = model.solver.cpu_ynn_fusions
        self.chunk = jit(self._chunk, ynn_fusions=self._ynn)
        self._batch_chunk = None
        self._one_member_chunk = None
        self._start = None  # the initial state, made once
        self._rollout_neighbors = None  # a neighbour list with head-room for rollouts, made once
        if self.case is not None:  # now, not inside a later trace: settling runs a host loop
            self._start = self.case.initial_state(self, self.model.scene)

    # ---- the pure interface --------------------------------------------------------------
    def params(self):
        """The parameter pytree (`jaxmps.params.Params`) of the case, or of the model's fluid
        and gravity with no tank motion when built from a model."""
        from . import params as pm
        if self.case is not None:
            return pm.of_case(self.case, self.model.solver.dtype)
        f, dt = self.model.fluid, self.model.solver.dtype
        return pm.Params(*(jnp.asarray(v, dt) for v in pm.Params(density=f.density, viscosity=f.viscosity,
                                                                  surface_tension=f.surface_tension,
                                                                  gravity=self.model.gravity)))

    def initial_state(self) -> State:
        """The state at t = 0: the case's (settled and with its initial wave, if it asks; made
        when the Simulation is), else the lattice at rest."""
        if self._start is None:
            with jax.ensure_compile_time_eval():  # concrete even when first asked for inside a trace
                self._start = self.init_fn()
        return self._start

    def _prepared(self):
        if self._rollout_neighbors is None:
            # head-room for the particles' motion over a rollout, where no host can reallocate
            with jax.ensure_compile_time_eval():
                self._rollout_neighbors = self.builder.allocate(self.initial_state().position, extra_capacity=64)
        return self.initial_state(), self._rollout_neighbors

    def rollout(self, params, n_steps: int, *, state: State | None = None, checkpoint_every: int | None = None,
                segment_steps: int | None = None) -> Rollout:
        """`n_steps` steps from `state` (default `initial_state()`) as one pure function of
        `params` (`jaxmps.params.Params`): differentiable through the time loop and, by its
        adjoint, the pressure solve; vmap it over a batch of params. No host checks run inside;
        `Rollout.ok` says whether every step would have passed them. `checkpoint_every` and
        `segment_steps`: as in `jaxmps.simulate.rollout` (memory, truncated gradients)."""
        from .params import split
        if not (isinstance(n_steps, int) and n_steps >= 1):
            raise ValueError(f"rollout: n_steps = {n_steps!r} must be an integer >= 1")
        start, neighbors = self._prepared()
        physics, excitation = split(params, self.model)
        final, readings, diags, overflow = rollout(self, start if state is None else state, neighbors, physics,
                                                   excitation, n_steps, checkpoint_every=checkpoint_every,
                                                   segment_steps=segment_steps)
        ok = (overflow == 0) & jnp.all(self.classify(diags) == OK)
        return Rollout(readings, final, diags, ok)

    def classify(self, diag: Diagnostics):
        s = self.model.solver
        code = jnp.int32(OK)
        # checked from least to most severe so that the most severe cause wins
        code = jnp.where(diag.cg_residual > s.cg_tol, CG_FAILED, code)
        code = jnp.where(diag.courant > s.courant_max, COURANT, code)
        code = jnp.where(diag.escaped > s.max_escaped * self.model.scene.n_fluid, ESCAPED, code)
        code = jnp.where(~diag.finite, NONFINITE, code)
        return code

    def _chunk(self, state, neighbors, physics, excitation, stop_step, step_fn=None):
        step_fn = self.step_fn if step_fn is None else step_fn

        def body(carry, _):
            state, neighbors, code, overflow = carry
            new, new_nbrs, diag = step_fn(state, neighbors, physics, excitation)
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
            params=None, physics=None, excitation=None, on_chunk: Callable | None = None,
            throw: bool = False, neighbors=None) -> Result:
        """Advance to `t_end` (or by `n_steps`) from `state` (default `initial_state()`) with
        `params` (default `params()`; or the solver's own `physics` and `excitation`).
        `on_chunk(Chunk)` is called after each completed chunk (saving, progress; an exception
        raised there stops the run after that chunk). With `throw` a failure raises RunFailed."""
        state = with_carried(self.model, self.initial_state() if state is None else state)
        if params is not None:
            from .params import split
            physics, excitation = split(params, self.model)
        physics = self.model.physics() if physics is None else physics
        excitation = self._excitation if excitation is None else excitation
        total = self._total(t_end, n_steps, int(state.step))
        nbrs = self.builder.allocate(state.position) if neighbors is None else neighbors
        allocate = lambda st, extra: self.builder.allocate(st.position, extra_capacity=extra)
        out = self._advance(self.chunk, state, nbrs, physics, excitation, total, allocate, on_chunk, batch=None)
        result = Result(out["state"], out["diagnostics"][0], out["time"][0], int(out["status"][0]),
                        out["message"][0], out["reallocations"], out["wall"], {k: v[0] for k, v in out["probes"].items()},
                        out["neighbors"])
        if result.status != OK and throw:
            raise RunFailed(result)
        return result

    def run_batch(self, physics, excitation, t_end: float | None = None, *, n_steps: int | None = None,
                  state: State | None = None, on_chunk: Callable | None = None, sharding=None) -> "BatchResult":
        """Run B members of this scene as one compiled program (`jax.vmap` over the members'
        traced parameters). `physics` and `excitation` are pytrees whose every leaf has the
        batch as its leading axis (see `jaxmps.sweep.members`); `state` is one state for all
        members (default: the lattice) or a batched one. The neighbour capacity is allocated from
        the worst member and shared, and an overflow in any member reruns the chunk for all. A
        member that fails (non-finite, CG, Courant, escaped) stops at its last good state with
        its reason while the others go on: no exception. `sharding` (a `jax.sharding.Sharding`
        of the batch axis) places the members across devices; results do not depend on it."""
        b = int(jax.tree_util.tree_leaves(physics)[0].shape[0])
        state = with_carried(self.model, self.init_fn() if state is None else state)
        if np.ndim(state.step) == 0:
            state = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (b, *jnp.shape(a))), state)
        total = self._total(t_end, n_steps, int(np.max(np.asarray(state.step))))
        put = (lambda tree: jax.device_put(tree, sharding)) if sharding is not None else (lambda tree: tree)
        physics, excitation = put(physics), put(excitation)

        def allocate(st, extra):
            return put(self._allocate_batch(np.asarray(st.position), extra))

        # a batch of one runs the single-member program: the same arithmetic as a separate run,
        # without the batch dimension that vmap gives every gather (benchmarks/results/batch_gather.md)
        chunk_fn = self.one_member_chunk if b == 1 else self.batch_chunk
        out = self._advance(chunk_fn, put(state), allocate(state, 0), physics, excitation, total,
                            allocate, on_chunk, batch=b)
        return BatchResult(out["state"], out["diagnostics"], out["time"], np.asarray(out["status"]),
                           list(out["message"]), out["reallocations"], out["wall"], out["probes"], out["steps"])

    @property
    def batch_chunk(self):
        if self._batch_chunk is None:
            # stop_step per member: a failed member is held at its last good state
            chunk = functools.partial(self._chunk, step_fn=self._batch_step_fn)
            self._batch_chunk = jit(jax.vmap(chunk, in_axes=(0, 0, 0, 0, 0), axis_name=BATCH_AXIS),
                                    ynn_fusions=self._ynn)
        return self._batch_chunk

    @property
    def one_member_chunk(self):
        """`batch_chunk`'s interface (leading axes of 1) on the single-member chunk."""
        if self._one_member_chunk is None:
            def chunk(state, nbrs, physics, excitation, stop):
                first = lambda tree: jax.tree_util.tree_map(lambda a: a[0], tree)
                out = self._chunk(first(state), first(nbrs), first(physics), first(excitation), stop[0],
                                  step_fn=self.step_fn)
                return jax.tree_util.tree_map(lambda a: a[None], out)
            self._one_member_chunk = jit(chunk, ynn_fusions=self._ynn)
        return self._one_member_chunk

    def _allocate_batch(self, positions, extra):
        return self.builder.allocate_batch(positions, extra)

    def _total(self, t_end, n_steps, start):
        if n_steps is None:
            if t_end is None:
                raise ValueError("run: give t_end or n_steps")
            return int(math.ceil(t_end / self.model.dt - 1e-9))
        return start + int(n_steps)

    def _advance(self, chunk_fn, state, nbrs, physics, excitation, total, allocate, on_chunk, batch):
        """The host loop shared by `run` (batch None) and `run_batch`: chunks until every member
        reached `total` or failed; overflow repair; per-member bookkeeping on leading axes."""
        model = self.model
        dt = model.dt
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
            stop_each = np.where(running, np.minimum(steps + self.chunk_steps, total), steps).astype(np.int32)
            stop = jnp.int32(stop_each[0]) if batch is None else jnp.asarray(stop_each)
            new_state, new_nbrs, code, overflow, (diag, readings, tt, accept, active) = chunk_fn(
                state, nbrs, physics, excitation, stop)
            if bool(np.any(np.asarray(overflow))):
                extra += max(8, capacity(nbrs) // 2)
                reallocations += 1
                nbrs = allocate(state, extra)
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
                on_chunk(Chunk(state, nbrs, jax.tree_util.tree_map(sel, d),
                               {k: sel(v) for k, v in probe_chunks[-1].items()}, sel(times[-1]),
                               None if batch is None else accept))
            for m in np.nonzero((code != OK) & (status == OK))[0]:
                status[m] = int(code[m])
                fail = int(np.argmax(active[m] & ~accept[m]))
                values = {k: float(v[m, fail]) for k, v in d._asdict().items()}
                step_no = int(lead(state.step)[m]) + 1
                message[m] = (f"stopped at step {step_no} (t = {step_no * dt:.6g} s): {CAUSES[int(code[m])]}; "
                              f"max speed {values['max_speed']:.4g} m/s, Courant {values['courant']:.3g} "
                              f"(bound {model.solver.courant_max}), CG {int(values['cg_iterations'])} iterations "
                              f"to residual {values['cg_residual']:.3g} (tol {model.solver.cg_tol}); "
                              f"the last good state is t = {float(lead(state.time)[m]):.6g} s")
                if code[m] == CG_FAILED:
                    message[m] += _solve_hint(model.solver, int(values["cg_iterations"]))
        escaped = lead(jnp.sum(state.escaped, axis=-1))
        for m in range(b):
            if escaped[m]:
                message[m] += (f"; {int(escaped[m])} fluid particle(s) left the domain and were frozen out of the "
                               f"flow (solver.max_escaped allows {model.solver.max_escaped * model.scene.n_fluid:.0f})")
        wall = _time.perf_counter() - t0
        mask = np.concatenate(accepts, axis=1) if accepts else np.zeros((b, 0), bool)
        keep = [mask[m] for m in range(b)]

        def per_member(chunks):
            full = np.concatenate(chunks, axis=1) if chunks else np.zeros((b, 0))
            return [full[m][keep[m]] for m in range(b)]

        names = Diagnostics._fields
        merged = [dict(zip(names, vals)) for vals in
                  zip(*(per_member([getattr(c, n) for c in diags]) for n in names))] if b else []
        probes = {p.name: per_member([c[p.name] for c in probe_chunks]) for p in self.probes}
        return {"state": state, "neighbors": nbrs, "diagnostics": merged, "time": per_member(times),
                "status": status, "message": message, "reallocations": reallocations, "wall": wall,
                "probes": probes, "steps": mask.sum(axis=1)}


@dataclasses.dataclass
class BatchResult:
    """A batch of members: per-member lists (ragged: a failed member has fewer steps)."""

    state: State  # batched: the last good state of every member
    diagnostics: list  # [member] -> {name: (T_m,)}
    time: list  # [member] -> (T_m,)
    status: np.ndarray  # (B,) OK or a failure code
    message: list  # [member] -> "completed" or the reason it stopped
    neighbor_reallocations: int
    wall_seconds: float
    probes: dict  # name -> [member] -> (T_m,)
    steps: np.ndarray  # (B,) accepted steps of each member

    @property
    def ok(self) -> np.ndarray:
        return self.status == OK


def rollout(simulation: Simulation, state: State, neighbors, physics, excitation, n_steps: int, *,
            checkpoint_every: int | None = None, segment_steps: int | None = None):
    """`n_steps` steps as one pure function of (state, physics, excitation): jit-able and
    differentiable (`jax.grad`, `jax.jvp`) through the scan and, by its adjoint, through the
    pressure solve. No host checks happen inside: give it a neighbour list with head-room
    (`builder.allocate(..., extra_capacity=...)`) and look at the returned flags.

    checkpoint_every: rematerialise in blocks of this many steps (`jax.checkpoint` on each
      block): reverse mode then stores one state per block and recomputes the block's steps,
      so memory grows as n_steps / k + k states instead of n_steps (measured in
      benchmarks/gradient_cost.py), for about one extra forward pass of compute.
    segment_steps: cut the derivative's path through the state every this many steps
      (`lax.stop_gradient` of the carried state): the gradient then holds each segment's start
      as given and sees only what the parameters do within a segment. The forward values are
      unchanged. This is the truncated gradient for long horizons, where the particle
      dynamics' tangent grows by a factor e^(lambda k) over k steps (docs/calibration.md).

    Returns (final state, {probe: (n_steps,)}, Diagnostics of (n_steps,), overflow flag)."""
    for name, v in (("checkpoint_every", checkpoint_every), ("segment_steps", segment_steps)):
        if v is not None and not (isinstance(v, int) and v >= 1):
            raise ValueError(f"rollout: {name} = {v!r} must be None or an integer >= 1")

    def body(carry, k):
        st, nb = carry
        if segment_steps is not None:
            cut = (k % segment_steps == 0) & (k > 0)
            st = jax.tree_util.tree_map(lambda a: jnp.where(cut, jax.lax.stop_gradient(a), a), st)
        new, nb, diag = simulation.step_fn(st, nb, physics, excitation)
        return (new, nb), ({p.name: p.reading(new) for p in simulation.probes}, diag)

    def steps(carry, ks):
        return jax.lax.scan(body, carry, ks)

    ks = jnp.arange(n_steps)
    carry = (with_carried(simulation.model, state), neighbors)
    if checkpoint_every is None or checkpoint_every >= n_steps:
        carry, out = steps(carry, ks)
    else:
        blocks, rest = divmod(n_steps, checkpoint_every)
        carry, out = jax.lax.scan(jax.checkpoint(steps), carry, ks[: blocks * checkpoint_every].reshape(blocks, -1))
        out = jax.tree_util.tree_map(lambda a: a.reshape(-1, *a.shape[2:]), out)
        if rest:
            carry, tail = steps(carry, ks[blocks * checkpoint_every:])
            out = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), out, tail)
    (state, neighbors), (readings, diags) = carry, out
    return state, readings, diags, neighbors.did_buffer_overflow


def settle(model: Model, duration: float, relaxation: float = 0.02, chunk_steps: int = 100) -> Settled:
    """Relax the scene's lattice start to hydrostatic equilibrium: run `duration` seconds with
    a fraction `relaxation` of the fluid velocity removed each step, no tank motion. A lattice
    start sinks by a fraction of a spacing as it settles and releases potential energy of the
    order of a small wave's energy (docs/method-choices.md); settling first keeps that out of the
    wave. Returns the settled positions and pressure: a run that starts from the positions alone
    starts its last pressure at zero, which the stable scheme's surface rows read (a kick of
    about 1% of sqrt(g h) in its first steps at l0 = 0.02 m, docs/method-choices.md)."""
    if duration <= 0:
        return Settled(model.scene.position, None)
    relaxed = dataclasses.replace(model, relaxation=float(relaxation), tank_acceleration=None)
    result = Simulation(relaxed, chunk_steps).run(t_end=duration, throw=True)
    return Settled(np.asarray(result.state.position), np.asarray(result.state.pressure))


class Settled(NamedTuple):
    """A settled start (`settle`): positions, and the last pressure (None: not settled)."""

    position: np.ndarray
    pressure: np.ndarray | None
