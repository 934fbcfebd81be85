"""The fit's objective: the model's readings at a record's times and the misfit to it, as pure
functions of theta = log(parameter values), checked as plain data before anything compiles.

The loss is the sum over the record's probes of mean((model + offset - data)^2) / var(data)
over the fit window and each probe's samples (records.py: any sampling, gaps allowed), the
model's readings (one per step, plus the start) interpolated linearly to the record's times
less a clock shift. The offset (the record's reading at the model's zero) is 0, given (removed
from the record) or fitted; the shift (record clock minus model clock) is 0 or fitted within a
window. Both are profiled out (the offset in closed form, the shift on a grid of half steps), so
an optimiser sees only the parameters.
"""
from __future__ import annotations

import math
import threading
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import gradient_memory
from .case import Case
from .params import CASE_FIELDS
from .records import ProbeData
from .simulation import Simulation
from .sweep import TRACED

SMOOTH_PROBE_KINDS = ("wave-column", "pressure", "fluid-pressure")
METHODS = ("adam", "gauss-newton")


class Objective(NamedTuple):
    """What `objective` builds: the model at the data's times and the loss, as pure functions of
    theta = log(parameter values), with the compiled programs kept for reuse (`fit(objective=)`)."""

    names: tuple
    theta0: object  # (P,) log start values
    n_steps: int
    data: ProbeData  # the windowed data, known offsets removed
    loss: Callable  # (theta, targets) -> (loss, Aux)
    readings: Callable  # (theta, shift) -> ({probe: model at the data times less shift}, a step failed)
    shifts: np.ndarray | None  # the candidate time shifts, or None
    fit_offset: bool
    used: dict  # probe -> (T,) bool: the samples the record holds
    norms: dict  # probe -> samples x variance of the (first) record: the loss's denominator
    plan: gradient_memory.GradientPlan | None  # reverse mode's checkpoints (None: forward mode only)
    dtype: object
    compiled: dict  # what `fit` compiled for this objective, by name
    segment_steps: int | None
    dt: float


class Aux(NamedTuple):
    """What the loss returns beside its value."""

    model: dict  # probe -> (T,) readings at the data times at the chosen shift, offset not added
    bad: object  # a forward step failed a check
    shift: object  # the chosen shift [s] (0 where none is fitted)
    offsets: dict  # probe -> offset (profiled, or 0)
    grid: object  # (S,) the loss at each candidate shift (or (1,))


def check_parameters(case: Case, parameters: dict):
    if not parameters:
        raise ValueError("fit: give at least one parameter, e.g. {'fluid.surface_tension': 0.05}")
    for name, value in parameters.items():
        if name not in TRACED:
            raise ValueError(f"fit: {name!r} is not a fittable parameter; the traced fields are {', '.join(TRACED)}")
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"fit: {name} = {value!r}: a start value must be a positive number (parameters are "
                             "fitted as log(value))")
    for kind in ("heave", "sway"):
        if any(n.startswith(f"motion.{kind}") for n in parameters) and getattr(case.motion, f"{kind}_amplitude") <= 0:
            raise ValueError(f"fit: the case has no {kind} (motion.{kind}_amplitude = 0), so none is compiled: "
                             f"give the case a {kind} before fitting its parameters")


def check_data(case: Case, data: ProbeData):
    """Every probe of the data is a smooth probe of the case (no jax: the CLI calls it first)."""
    kinds = {p.name: p.kind for p in case.probes}
    for name in data.values:
        if name not in kinds:
            raise ValueError(f"fit: the data's probe {name!r} is not a probe of case {case.name!r} "
                             f"(its probes: {', '.join(kinds) or 'none'}); name the column after one, or pick "
                             "one with probe=/--probe")
        if kinds[name] not in SMOOTH_PROBE_KINDS:
            raise ValueError(f"fit: probe {name!r} is a {kinds[name]!r} probe, piecewise constant in the particle "
                             f"positions (zero gradient almost everywhere); fit a smooth probe: "
                             f"{', '.join(SMOOTH_PROBE_KINDS)}")


def check_options(case: Case, data: ProbeData, *, window=None, offset=None, time_shift=None, method="adam"):
    """The fit's own options, as plain data (the CLI calls it before jax loads); returns the
    windowed record with known offsets removed, and the shift window."""
    if method not in METHODS:
        raise ValueError(f"fit: method = {method!r} must be one of {', '.join(METHODS)}")
    t = data.time
    lo, hi = (t[0], t[-1]) if window is None else (float(window[0]), float(window[1]))
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ValueError(f"fit: window = {window!r} must be two finite times T0 < T1 [s]")
    windowed = data.window(lo, hi)
    for name, v in windowed.values.items():
        if np.isfinite(v).sum() < 2:
            raise ValueError(f"fit: window [{lo:g}, {hi:g}] s holds {int(np.isfinite(v).sum())} samples of probe "
                             f"{name!r} in {data.source} (its time axis runs {t[0]:g}..{t[-1]:g} s); it needs at least 2")
    if offset is not None and offset != "fit":
        if not isinstance(offset, dict):
            raise ValueError(f"fit: offset = {offset!r} must be None, 'fit' or {{probe: value}} (a known offset "
                             "removed from the record)")
        for name, value in offset.items():
            if name not in windowed.values:
                raise ValueError(f"fit: offset names probe {name!r}, which the data does not hold "
                                 f"({', '.join(windowed.values)})")
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"fit: offset of {name!r} = {value!r} must be a finite number (the probe's unit)")
        windowed = windowed._replace(values={k: v - offset.get(k, 0.0) for k, v in windowed.values.items()})
    shifts = None
    if time_shift is not None:
        s_lo, s_hi = (float(x) for x in time_shift)
        if not (math.isfinite(s_lo) and math.isfinite(s_hi) and s_hi > s_lo):
            raise ValueError(f"fit: time_shift = {time_shift!r} must be a window LO < HI [s] of the record's clock "
                             "less the model's")
        first = windowed.time[0]
        if first - s_hi < 0:
            raise ValueError(f"fit: the window's first sample at {first:g} s would come before the model's start "
                             f"for a time shift of {s_hi:g} s; start the window at {s_hi:g} s or later, or narrow "
                             "the shift window")
        shifts = (s_lo, s_hi)
    if windowed.time[-1] - (shifts[0] if shifts else 0.0) < 0:
        raise ValueError(f"fit: window [{lo:g}, {hi:g}] s ends before the model starts")
    if windowed.time[0] < 0 and shifts is None:
        raise ValueError(f"fit: window starts at {windowed.time[0]:g} s; the model starts at t = 0 (give a "
                         "time_shift window where the record's clock is another)")
    return windowed, shifts


def objective(case: Case, data: ProbeData, parameters: dict, *, window=None, segment_steps=None,
              checkpoint_every="auto", memory_limit=None, offset=None, time_shift=None,
              reverse: bool = True) -> Objective:
    """The loss as a pure function of theta = log(parameter values), ready for jax.grad; with
    `reverse`, the rematerialisation reverse mode needs is planned (and refused where nothing fits)."""
    check_parameters(case, parameters)
    check_data(case, data)
    windowed, shift_window = check_options(case, data, window=window, offset=offset, time_shift=time_shift)
    case = case.override(dict(parameters))  # compiles what the start values need (surface tension on)
    dt = case.time.dt
    shifts = None
    if shift_window is not None:
        count = int(math.ceil((shift_window[1] - shift_window[0]) / (dt / 2))) + 1
        if count > 4001:
            raise ValueError(f"fit: the time-shift window {shift_window} s holds {count} half steps; at most 4001")
        shifts = np.linspace(shift_window[0], shift_window[1], max(count, 3))
    n_steps = int(math.ceil((windowed.time[-1] - (shifts[0] if shifts is not None else 0.0)) / dt - 1e-9))

    sim = Simulation(case, probes=list(windowed.values))
    plan = (gradient_memory.plan(sim, n_steps, memory_limit=memory_limit, checkpoint_every=checkpoint_every,
                                 what="fit") if reverse else None)
    state0 = sim.initial_state()
    dtype = sim.model.solver.dtype
    names = tuple(parameters)
    base = sim.params()
    t_model = jnp.arange(n_steps + 1, dtype=dtype) * dt
    t_data = jnp.asarray(windowed.time, dtype)
    used = {k: np.isfinite(v) for k, v in windowed.values.items()}
    masks = {k: jnp.asarray(u, dtype) for k, u in used.items()}
    counts = {k: float(u.sum()) for k, u in used.items()}
    norms = {k: counts[k] * (float(np.nanvar(v)) or 1.0) for k, v in windowed.values.items()}
    initial = {p.name: p.reading(state0) for p in sim.probes}
    checkpoints = plan.checkpoint_every if plan is not None else None
    fit_offset = offset == "fit"

    def series(theta):
        params = base._replace(**{CASE_FIELDS[n]: jnp.exp(theta[i]) for i, n in enumerate(names)})
        out = sim.rollout(params, n_steps, checkpoint_every=checkpoints, segment_steps=segment_steps)
        return {k: jnp.concatenate([initial[k][None], out.probes[k]]) for k in initial}, ~out.ok

    def at_times(s, shift):
        return {k: jnp.interp(t_data - shift, t_model, v) for k, v in s.items()}

    def readings(theta, shift):
        s, bad = series(theta)
        return at_times(s, shift), bad

    def misfit(at, targets):
        total, offsets = 0.0, {}
        for k, target in targets.items():
            diff = masks[k] * (target - at[k])
            offsets[k] = jnp.sum(diff, -1) / counts[k] if fit_offset else jnp.zeros(diff.shape[:-1], dtype)
            total = total + jnp.sum(masks[k] * (diff - offsets[k][..., None]) ** 2, -1) / norms[k]
        return total, offsets

    def loss(theta, targets):
        s, bad = series(theta)
        if shifts is None:
            at = at_times(s, 0.0)
            value, offsets = misfit(at, targets)
            return value, Aux(at, bad, jnp.zeros((), dtype), offsets, value[None])
        candidates = jnp.asarray(shifts, dtype)
        at_all = jax.vmap(lambda sh: at_times(s, sh))(candidates)
        grid, offsets_all = misfit(at_all, targets)
        j = jnp.argmin(jax.lax.stop_gradient(grid))  # the profiled shift: dL/dtheta there is the partial one
        at = {k: v[j] for k, v in at_all.items()}
        return grid[j], Aux(at, bad, candidates[j], {k: v[j] for k, v in offsets_all.items()}, grid)

    theta0 = jnp.log(jnp.asarray([parameters[n] for n in names], dtype))
    return Objective(names, theta0, n_steps, windowed, loss, readings, shifts, fit_offset, used, norms, plan, dtype, {},
                     segment_steps, dt)


def targets_of(obj: Objective, data: ProbeData) -> dict:
    """The record's values on the objective's samples (NaN where missing, set to 0 and masked)."""
    if set(data.values) != set(obj.data.values) or data.time.shape != obj.data.time.shape \
            or not np.allclose(data.time, obj.data.time):
        raise ValueError("fit: the data's time axis and probes differ from the objective's (an objective is "
                         "reused only for records on the same samples)")
    return {k: jnp.asarray(np.nan_to_num(v), obj.dtype) for k, v in data.values.items()}


def compiled_once(obj: Objective, key: str, fn, args, limit, what: str):
    """`fn` (a jitted function) compiled for `args`, once per objective; with `limit` seconds,
    a compile that runs longer is refused (ValueError) and left to finish in the background."""
    if key in obj.compiled:
        return obj.compiled[key]
    box = {}

    def work():
        try:
            box["compiled"] = fn.lower(*args).compile()
        except BaseException as e:  # handed to the caller's thread
            box["error"] = e
    if limit is None:
        work()
    else:
        worker = threading.Thread(target=work, daemon=True)
        worker.start()
        worker.join(limit)
        if worker.is_alive():
            raise ValueError(f"fit: compiling {what} over {obj.n_steps} steps took longer than compile_limit = "
                             f"{limit:g} s; raise the limit (--compile-limit), or shorten the window")
    if "error" in box:
        raise box["error"]
    obj.compiled[key] = box["compiled"]
    return box["compiled"]
