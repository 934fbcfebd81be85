"""Batched sweeps: one scene, B members that differ only in traced parameters (tank motion,
fluid properties, gravity), run as one compiled program with `jax.vmap`, sharded over the batch
when there are several devices.

    result = sweep.run(case, {"motion.heave_omega": [7.0, 8.3, 9.5]}, t_end=20.0)
    result.summary["max_wall_elevation"], result.status, result.message

Members are checked field by field before anything compiles (signs, types; a member may not
switch on a motion the case has off, since which motions exist is compiled in). The pre-run
Courant estimate of a single run is not applied per member: a sweep is how one finds where a
tank goes unstable, so a member past the bound runs and stops with its reason (result codes,
`throw=False` semantics) while the others finish.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import os
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import analysis
from .case import Case
from .params import CASE_FIELDS, Fluid, MotionSpec, Params, as_arrays, of_case
from .results import BatchResult
from .simulation import Setup, Simulation
from .theory import omega_n

MOTION_FIELDS = tuple(f.name for f in dataclasses.fields(MotionSpec))
FLUID_FIELDS = tuple(f.name for f in dataclasses.fields(Fluid))
TRACED = tuple(CASE_FIELDS)  # the fields of `Params` by their case-file names


class Members(NamedTuple):
    """The batch: per-member values of the varied fields, and the parameter pytree they make."""

    values: dict  # "section.field" -> (B,) array
    params: Params  # (B,) leaves
    size: int


def grid(**axes) -> dict:
    """The outer product of value lists: grid(**{"motion.heave_omega": w, "motion.heave_amplitude": a})
    gives every (w, a) pair, omega varying slowest."""
    keys = list(axes)
    combos = list(itertools.product(*(list(axes[k]) for k in keys)))
    return {k: [c[i] for c in combos] for i, k in enumerate(keys)}


def members(case: Case, changes: dict) -> Members:
    """Validate the members' values (`check_members`) and build the batched parameter pytree."""
    values, b = check_members(case, changes)
    return Members(values, traced(case, {k: np.asarray(v) for k, v in values.items()}), b)


def check_members(case: Case, changes: dict):
    """The members' values checked as plain data, field by field, before anything is built:
    ({"section.field": (B,) array}, B)."""
    if not changes:
        raise ValueError("sweep: give at least one field to vary, e.g. {'motion.heave_omega': [...]}")
    sizes = set()
    values = {}
    for key, vals in changes.items():
        if key not in TRACED:
            raise ValueError(f"sweep: {key!r} cannot vary within one compiled batch; the traced fields are "
                             f"{', '.join(TRACED)} (others change the compiled program: run them separately)")
        arr = np.atleast_1d(np.asarray(vals, float))
        if arr.ndim != 1 or not np.all(np.isfinite(arr)):
            raise ValueError(f"sweep: {key}: {list(np.ravel(vals))} must be a list of finite numbers")
        sizes.add(len(arr))
        values[key] = arr
    if len(sizes) != 1:
        raise ValueError(f"sweep: the varied fields have different lengths {sorted(sizes)}; use sweep.grid(...) "
                         "for an outer product")
    b = sizes.pop()
    for m in range(b):  # each member through the same field checks as a case file
        motion = {f: values.get(f"motion.{f}", [getattr(case.motion, f)] * b)[m] for f in MOTION_FIELDS}
        fluid = {f: values.get(f"fluid.{f}", [getattr(case.fluid, f)] * b)[m] for f in FLUID_FIELDS}
        try:
            MotionSpec(**{k: float(v) for k, v in motion.items()})
            Fluid(**{k: float(v) for k, v in fluid.items()})
        except ValueError as e:
            raise ValueError(f"sweep member {m}: {e}") from None
        for kind, on in (("heave", case.motion.heave_amplitude > 0), ("sway", case.motion.sway_amplitude > 0)):
            if motion[f"{kind}_amplitude"] > 0 and not on:
                raise ValueError(f"sweep member {m}: motion.{kind}_amplitude = {motion[f'{kind}_amplitude']} but "
                                 f"the case has no {kind} (motion.{kind}_amplitude = 0 there), so none is compiled; "
                                 f"give the case a {kind} first")
        if ((case.fluid.surface_tension > 0) != (fluid["surface_tension"] > 0)) and "fluid.surface_tension" in values:
            raise ValueError(f"sweep member {m}: fluid.surface_tension = {fluid['surface_tension']}: surface tension "
                             "on or off is compiled in; vary it within > 0 for a case with surface tension")
    return values, b


def traced(case: Case, values: dict) -> Params:
    """The case's parameter pytree with the given fields replaced: `values` maps "section.field"
    names of TRACED to arrays of one common shape S (a batch (B,), or () for one run, traced
    values included); the other fields take the case's value, broadcast to S."""
    dtype = case.solver.dtype
    return as_arrays(of_case(case, dtype)._replace(**{CASE_FIELDS[k]: v for k, v in values.items()}), dtype)


def default_sharding(size: int):
    """The batch axis over all devices when there are several and they divide the batch; else None."""
    devices = jax.devices()
    if len(devices) < 2 or size % len(devices):
        return None
    return NamedSharding(Mesh(np.array(devices), ("batch",)), PartitionSpec("batch"))


@dataclasses.dataclass
class SweepResult:
    case: Case
    values: dict  # "section.field" -> (B,)
    batch: object  # simulate.BatchResult: per-member histories, status, messages
    summary: dict  # name -> (B,)
    omega_1: float  # rad/s, the tank's first natural frequency along x (nan for other scenes)

    @property
    def status(self):
        return self.batch.status

    @property
    def message(self):
        return self.batch.message


def _response_probe(case) -> str | None:
    names = [p.name for p in case.probes if p.kind in ("wave", "wave-column")]
    for preferred in ("side", "side-column"):
        if preferred in names:
            return preferred  # off the centre line, where odd modes have their node
    return names[0] if names else None


def summarise(case, batch, omega_1: float, response: str | None = None) -> dict:
    """Per member: the maximum wall elevation, the dominant response frequency (units of omega_1)
    and the envelope growth rate of the response probe over the second half of its record."""
    b = len(batch.status)
    out = {"max_wall_elevation": np.full(b, np.nan), "response_omega": np.full(b, np.nan),
           "growth_rate": np.full(b, np.nan), "last_good_time": np.array([t[-1] if len(t) else 0.0 for t in batch.time])}
    walls = [p.name for p in case.probes if p.kind == "wall-max"]
    response = response or _response_probe(case)
    for m in range(b):
        t = batch.time[m]
        if walls and len(t):
            out["max_wall_elevation"][m] = float(np.max(batch.probes[walls[0]][m]))
        if response and len(t) > 32:
            x = batch.probes[response][m]
            unit = omega_1 if math.isfinite(omega_1) else 1.0
            out["response_omega"][m] = analysis.dominant_frequency(t, x, unit=unit, min_omega=0.25 * unit)
            try:
                out["growth_rate"][m] = analysis.envelope_growth_rate(t, x, (0.5 * t[-1], t[-1]))
            except ValueError:
                pass  # too few extrema: left nan
    return out


def _slice(tree, lo, hi):
    return None if tree is None else jax.tree_util.tree_map(lambda a: a[lo:hi], tree)


def member_bytes(scene, solver) -> int:
    """An estimate of one member's memory in a batch: the pair arrays dominate (neighbour ids,
    offsets, distances and weights of every slot of every row, a few of each alive at once),
    about 128 bytes per slot in float32, twice that in float64, plus the state; above XLA's own
    memory analysis of the compiled batch (benchmarks/results/sweep_cost.md), so that the
    estimate errs on the safe side."""
    slots = math.ceil(solver.neighbors.capacity_multiplier * (math.pi if scene.dimension == 2 else 4.19) *
                      solver.operators.re_laplacian ** scene.dimension * 1.3) + 8
    width = 8 if solver.compile.precision == "float64" else 4
    return int(scene.n_particles * (slots * 32 * width + 16 * scene.dimension * width))


def available_bytes() -> int:
    """Memory a batch may use: half of what the device reports free (an accelerator's memory
    statistics, the host's available pages on a CPU), 2 GiB where neither is known."""
    try:
        stats = jax.devices()[0].memory_stats() or {}
        if "bytes_limit" in stats:
            return int(0.5 * (stats["bytes_limit"] - stats.get("bytes_in_use", 0)))
        return int(0.5 * os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 2 * 2**30


def default_batch_size(scene, solver, size: int) -> int:
    """On a CPU, 1: members one after another ran faster there than any vmapped batch measured
    (0.6-0.9 of their throughput at 1-16 members: a batch's gathers carry a batch dimension and
    its working set leaves the cache; benchmarks/results/sweep_cost.md, batch_gather.md). On an
    accelerator, as many members as fit in `available_bytes()` by `member_bytes`, at most all."""
    if jax.devices()[0].platform == "cpu":
        return 1
    return int(max(1, min(size, available_bytes() // max(member_bytes(scene, solver), 1))))


def batches(size: int, batch_size: int) -> list:
    """The sweep's members in consecutive batches of `batch_size` (the last may be smaller)."""
    return [slice(lo, min(lo + batch_size, size)) for lo in range(0, size, batch_size)]


def run(case, changes: dict, t_end: float | None = None, *, sharding="auto",
        on_chunk: Callable | None = None, response: str | None = None, batch_size: int | None = None,
        skip: Callable | None = None, on_batch: Callable | None = None) -> SweepResult:
    """Run the members of `changes` ({"section.field": [values...]}, equal lengths) of one case
    (a `Case`, or its `Setup` where the caller has built it).

    The members run as vmapped batches of `batch_size` (default `default_batch_size`: one member
    at a time on a CPU; on an accelerator as many as fit in half the free memory by
    `member_bytes`, all of them when they fit), one after another; `on_chunk` gets
    each batch's chunks with `Chunk.members` saying which members they are. `skip(members)`
    (a slice) may say that a batch is already done (`jaxmps sweep --resume`); its members are
    then absent from the result (status -2, no steps). `on_batch(members, batch)` is called
    as each batch ends, with its BatchResult (the sweep file records it). A process of a sweep
    spread over several (`jaxmps.distributed`) skips the batches of the others."""
    setup = case if isinstance(case, Setup) else case.build()
    case, model = setup.case, setup.model
    batch_members = members(case, changes)
    b = batch_members.size
    batch_size = default_batch_size(setup.scene, model.solver, b) if batch_size is None else batch_size
    if not (isinstance(batch_size, int) and batch_size >= 1):
        raise ValueError(f"sweep: batch_size = {batch_size!r} must be an integer >= 1")
    sim = Simulation(setup)
    state = setup.start
    t_end = case.time.t_end if t_end is None else t_end
    parts = []
    for part in batches(b, batch_size):
        if skip is not None and skip(part):
            continue
        size = part.stop - part.start
        shard = default_sharding(size) if sharding == "auto" else sharding
        forward = None if on_chunk is None else (lambda chunk, part=part: on_chunk(chunk._replace(members=part)))
        parts.append((part, sim.run_batch(_slice(batch_members.params, part.start, part.stop), t_end=t_end,
                                          state=state, on_chunk=forward, sharding=shard)))
        if on_batch is not None:
            on_batch(part, parts[-1][1])
    batch = _merge(parts, b)
    w1 = omega_n(1, case.scene.tank[0], case.scene.depth, case.gravity) if case.scene.type == "tank" else math.nan
    return SweepResult(case, batch_members.values, batch, summarise(case, batch, w1, response), w1)


def _merge(parts, size: int):
    """One BatchResult of `size` members from the batches that ran; members of skipped batches
    have status -2 ("not run here"), no steps and no state."""
    if len(parts) == 1 and parts[0][0] == slice(0, size):
        return parts[0][1]
    status = np.full(size, -2)
    message = ["not run here (done before: --resume)"] * size
    steps = np.zeros(size, int)
    times = [np.zeros(0)] * size
    diags = [{}] * size
    probes: dict = {}
    states, wall, realloc = [], 0.0, 0
    for part, r in parts:
        idx = range(part.start, part.stop)
        status[part] = r.status
        steps[part] = r.steps
        for k, m in enumerate(idx):
            message[m], times[m], diags[m] = r.message[k], r.time[k], r.diagnostics[k]
        for name, series in r.probes.items():
            probes.setdefault(name, [np.zeros(0)] * size)
            for k, m in enumerate(idx):
                probes[name][m] = series[k]
        states.append(r.state)
        wall += r.wall_seconds
        realloc += r.neighbor_reallocations
    state = jax.tree_util.tree_map(lambda *a: jnp.concatenate(a), *states) if states else None
    return BatchResult(state, diags, times, status, message, realloc, wall, probes, steps)
