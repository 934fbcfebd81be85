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

from .compile import jit
from .neighbors import NeighborBuilder, capacity
from .step import Diagnostics, Model, State, stepper

OK, NONFINITE, CG_FAILED, COURANT, ESCAPED = 0, 1, 2, 3, 4
CAUSES = {
    NONFINITE: "the state went non-finite (NaN or inf in position, velocity or pressure)",
    CG_FAILED: "the pressure solve did not converge",
    COURANT: "the Courant number passed its bound",
    ESCAPED: "more fluid particles left the domain than solver.max_escaped allows (they are frozen and "
             "taken out of the flow; a run that loses this much fluid no longer conserves it)",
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
    # batches (run_batch): the fields above are (B, chunk_steps), and this (B, chunk_steps) mask
    # says which steps each member accepted; None for a single run (already filtered)
    accepted: np.ndarray | None = None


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
        self._ynn = model.solver.cpu_ynn_fusions
        self.chunk = jit(self._chunk, ynn_fusions=self._ynn)
        self._batch_chunk = None

    def classify(self, diag: Diagnostics):
        s = self.model.solver
        code = jnp.int32(OK)
        # checked from least to most severe so that the most severe cause wins
        code = jnp.where(diag.cg_residual > s.cg_tol, CG_FAILED, code)
        code = jnp.where(diag.courant > s.courant_max, COURANT, code)
        code = jnp.where(diag.escaped > s.max_escaped * self.model.scene.n_fluid, ESCAPED, code)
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
        state = self.init_fn() if state is None else state
        physics = self.model.physics() if physics is None else physics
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
        state = self.init_fn() if state is None else state
        if np.ndim(state.step) == 0:
            state = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (b, *jnp.shape(a))), state)
        total = self._total(t_end, n_steps, int(np.max(np.asarray(state.step))))
        put = (lambda tree: jax.device_put(tree, sharding)) if sharding is not None else (lambda tree: tree)
        physics, excitation = put(physics), put(excitation)

        def allocate(st, extra):
            return put(self._allocate_batch(np.asarray(st.position), extra))

        out = self._advance(self.batch_chunk, put(state), allocate(state, 0), physics, excitation, total,
                            allocate, on_chunk, batch=b)
        return BatchResult(out["state"], out["diagnostics"], out["time"], np.asarray(out["status"]),
                           list(out["message"]), out["reallocations"], out["wall"], out["probes"], out["steps"])

    @property
    def batch_chunk(self):
        if self._batch_chunk is None:
            # stop_step per member: a failed member is held at its last good state
            self._batch_chunk = jit(jax.vmap(self._chunk, in_axes=(0, 0, 0, 0, 0)), ynn_fusions=self._ynn)
        return self._batch_chunk

    def _allocate_batch(self, positions, extra):
        """One list per member with a shared capacity (the worst member's) and cell capacity,
        stacked along the batch axis."""
        lists = [self.builder.allocate(jnp.asarray(p), extra_capacity=extra) for p in positions]
        k = max(capacity(n) for n in lists)
        cells = max(int(n.wide.cell_list_capacity or 0) for n in lists)
        lists = [self.builder.allocate(jnp.asarray(p), extra_capacity=extra + k - capacity(n))
                 for p, n in zip(positions, lists)]
        # jax-md builds new cell-list functions per allocation; equal parameters make them
        # interchangeable, and one shared set is what lets the lists stack as a pytree
        slots = max(n.density_slots for n in lists)
        lists = [n.set(cell_list_capacity=cells or None, max_occupancy=k, cell_list_fn=lists[0].wide.cell_list_fn,
                       density_slots=slots) for n in lists]
        return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *lists)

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
    carry = (state, neighbors)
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
