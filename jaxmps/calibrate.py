"""Fitting traced model parameters (the surface-tension coefficient first) to probe records, with
a standard error for each.

    data = calibrate.load_data("probe.csv", probe="side")        # or a run's run.h5, or arrays
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.03})
    result.summary(), result.uncertainty, result.correlation, result.history["loss"]

The parameters are fitted as theta = log(value) (positive, with relative steps) to the misfit
of `objective.py` (offsets and a clock shift profiled out). Optimisers: Gauss-Newton
(Levenberg-Marquardt) on forward-mode Jacobians, the default (a few parameters, a few
iterations, no stored residuals), or an optax GradientTransformation on reverse-mode gradients
(`gradient_memory.plan` picks the rematerialisation for the memory there is). The standard
errors are Gauss-Newton's (uncertainty.py). Long windows: the exact gradient stops pointing at
the minimum past the scene's gradient horizon (horizon.py); `segment_steps` truncates it,
`window` picks the part of the record to fit.
"""
from __future__ import annotations

import dataclasses
import time as _time
from typing import Callable

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from .case import Case
from .compile import jit
from .horizon import HORIZON_GROWTH, gradient_horizon, horizon_note, tangent_growth  # noqa: F401
from .io import write_config
from .objective import (METHODS, SMOOTH_PROBE_KINDS, Aux, Objective, check_data, check_options,  # noqa: F401
                        check_parameters, compiled_once, objective, targets_of)
from .params import BY_NAME, CASE_FIELDS
from .records import ProbeData, data_from_arrays, load_data  # noqa: F401  (the calibration's inputs)
from .sweep import TRACED
from .uncertainty import Uncertainty, gauss_newton


@dataclasses.dataclass
class FitResult:
    parameters: dict  # name -> fitted value
    start: dict  # name -> start value
    history: dict  # "loss" (K,), each parameter (K,), "gradient:<name>" (K,) d loss / d log value
    converged: bool
    message: str
    compile_seconds: float
    wall_seconds: float
    model: dict  # probe name -> (T,) the fitted model's readings at `time`, offset added
    time: np.ndarray | None = None  # (T,) the data times fitted (the window's)
    uncertainty: dict = dataclasses.field(default_factory=dict)  # name -> one standard error (its unit)
    correlation: np.ndarray | None = None  # (Z, Z) over `estimated`
    estimated: tuple = ()  # the parameters, then "time_shift" and "offset:<probe>" where fitted
    offsets: dict = dataclasses.field(default_factory=dict)  # probe -> the record's reading at the model's 0
    time_shift: float | None = None  # record clock - model clock [s], where fitted
    noise: dict = dataclasses.field(default_factory=dict)  # probe -> residual standard deviation
    notes: tuple = ()  # what the fit said before it compiled (memory plan, gradient horizon)

    def case(self, case: Case) -> Case:
        """`case` with the fitted values."""
        return case.override(self.parameters)

    def summary(self) -> list[str]:
        """One line per estimate: `surface_tension = 0.0731 +- 0.0012 N/m`."""
        values = {**self.parameters, **({"time_shift": self.time_shift} if self.time_shift is not None else {}),
                  **{f"offset:{k}": v for k, v in self.offsets.items() if f"offset:{k}" in self.estimated}}
        lines = []
        for name, value in values.items():
            unit = BY_NAME[CASE_FIELDS[name]].unit if name in CASE_FIELDS else ("s" if name == "time_shift" else "")
            se = self.uncertainty.get(name)
            short = name.rpartition(".")[2]
            lines.append(f"{short} = {value:.4g}" + (f" +- {se:.2g}" if se is not None and np.isfinite(se) else "")
                         + (f" {unit}" if unit else ""))
        return lines


def default_optimizer(learning_rate: float = 0.1, decay: float = 0.97, clip: float = 10.0):
    """Adam on theta = log(value), learning rate `learning_rate` decaying by `decay` per
    iteration, after clipping the gradient's norm to `clip`. The clip bounds what one outsized
    gradient can do: over windows longer than the tangent growth allows, exact gradients reach
    far beyond the loss's slope of order 1 (docs/calibration.md), and unclipped such a value
    fills Adam's second moment and stalls the next steps. The loss is normalised by the data's
    variance, so gradients of order 1-10 are the normal range."""
    import optax
    return optax.chain(optax.clip_by_global_norm(clip),
                       optax.adam(optax.exponential_decay(learning_rate, transition_steps=1, decay_rate=decay)))


def fit(case: Case, data: ProbeData, parameters: dict, *, iterations: int = 40, method: str = "gauss-newton",
        optimizer=None, window=None, segment_steps: int | None = None, checkpoint_every="auto",
        memory_limit: float | None = None, compile_limit: float | None = None, offset=None, time_shift=None,
        horizon: bool = True, uncertainty: bool = True, progress: bool = False, xtol: float = 1e-3,
        patience: int = 3, on_iteration: Callable | None = None, on_note: Callable | None = None,
        prepared: Objective | None = None, continuation=None) -> FitResult:
    """Fit `parameters` ({"fluid.surface_tension": start, ...}) of `case` to `data`.

    method: "gauss-newton" (the default: Levenberg-Marquardt on forward-mode Jacobians, one
      tangent per parameter; a few iterations, no stored residuals, so no memory that grows with
      the window) or "adam" (reverse-mode gradients and `optimizer`, an optax
      GradientTransformation on theta = log(value), default `default_optimizer()`: clipped Adam,
      10% relative steps decaying by 3% per iteration; many parameters).
    offset: None (the record reads 0 at the model's 0), {probe: value} (a known offset, removed
      from the record) or "fit" (one per probe, fitted). time_shift: None, or (lo, hi) s, the
      window in which the record's clock less the model's is fitted.
    checkpoint_every: "auto" (chosen for `memory_limit` bytes, default half the device's free
      memory: `gradient_memory.plan`), None, an int or a nested tuple. compile_limit: seconds a
      compile may take before the fit is refused. horizon: measure the scene's gradient horizon
      and say when the window is longer (a note). uncertainty: Gauss-Newton standard errors.
    Stops after `iterations`, or once every theta moved less than `xtol` (relative change of
    the value) in `patience` consecutive iterations (Gauss-Newton: in one), or with a message
    when a forward run fails. Returns the parameters (and model) of the lowest loss seen, not the
    last iterate: a loss of a particle run is piecewise smooth (surface flags switch as a
    parameter moves), so near the minimum its pathwise gradient can point the optimiser uphill
    for a while (docs/calibration.md). on_iteration(k, values, loss) is called each iteration;
    on_note(text) with each note (the memory plan, the horizon) before anything compiles.
    Refuses (ValueError) bad input, a gradient that cannot fit in memory and a compile over
    `compile_limit`, each in one line. `prepared` (an `objective(...)`) reuses one built and
    compiled before, for records on the same samples with the same options (several noisy
    records of one scene).
    continuation: fractions of the window, increasing, each below 1 (e.g. (0.5,)): the fit runs
      over the window's first fraction, then each longer one, then the whole window, each stage
      from the last one's parameters. A record of many oscillation periods fitted from a far
      start has local minima (the model's phase slips by whole periods against the data's); a
      short window has none, and its fit starts the longer one inside the basin
      (docs/calibration.md). The result is the last stage's, its history every stage's
      (`on_iteration` counts each stage's iterations from 0)."""
    kwargs = dict(iterations=iterations, method=method, optimizer=optimizer, segment_steps=segment_steps,
                  checkpoint_every=checkpoint_every, memory_limit=memory_limit, compile_limit=compile_limit,
                  offset=offset, time_shift=time_shift, progress=progress, xtol=xtol, patience=patience,
                  on_iteration=on_iteration, on_note=on_note)
    stages = check_continuation(continuation, prepared)
    if stages:
        # the whole window is checked before the first stage compiles
        check_options(case, data, window=window, offset=offset, time_shift=time_shift, method=method)
        lo, hi = (data.time[0], data.time[-1]) if window is None else (float(window[0]), float(window[1]))
        start, done = dict(parameters), []
        for f in stages:
            part = _fit_window(case, data, start, window=(lo, lo + f * (hi - lo)), horizon=False, uncertainty=False,
                               **kwargs)
            done.append((f, part))
            start = dict(part.parameters)
        result = _fit_window(case, data, start, window=window, horizon=horizon, uncertainty=uncertainty,
                             from_stage=True, **kwargs)
        result.start = dict(parameters)
        result.history = {k: np.concatenate([*(r.history[k] for _, r in done), v]) for k, v in result.history.items()}
        lines = tuple(f"continuation: the window's first {f:g} ({lo:g}..{lo + f * (hi - lo):g} s) from "
                      + ", ".join(f"{n} = {v:.6g}" for n, v in r.start.items()) + " -> "
                      + ", ".join(f"{n} = {v:.6g}" for n, v in r.parameters.items()) + f" ({r.message})"
                      for f, r in done)
        result.notes = lines + result.notes
        result.wall_seconds += sum(r.wall_seconds for _, r in done)
        return result
    return _fit_window(case, data, parameters, window=window, horizon=horizon, uncertainty=uncertainty,
                       prepared=prepared, **kwargs)


def _fit_window(case: Case, data: ProbeData, parameters: dict, *, iterations, method, optimizer, window,
               segment_steps, checkpoint_every, memory_limit, compile_limit, offset, time_shift, horizon,
               uncertainty, progress, xtol, patience, on_iteration, on_note, prepared=None,
               from_stage: bool = False) -> FitResult:
    """`fit` over one window. `from_stage`: the start is an earlier stage's fit, so a loss that
    does not fall is that fit's minimum, not a stall beyond the gradient horizon."""
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"fit: iterations = {iterations!r} must be an integer >= 1")
    if compile_limit is not None and not (isinstance(compile_limit, (int, float)) and compile_limit > 0):
        raise ValueError(f"fit: compile_limit = {compile_limit!r} must be None or a positive number of seconds")
    check_parameters(case, parameters)
    check_data(case, data)
    windowed, _ = check_options(case, data, window=window, offset=offset, time_shift=time_shift, method=method)
    notes = []

    def note(text):
        notes.append(text)
        if on_note is not None:
            on_note(text)
    t0 = _time.perf_counter()
    obj = prepared or objective(case, data, parameters, window=window, segment_steps=segment_steps,
                                checkpoint_every=checkpoint_every, memory_limit=memory_limit, offset=offset,
                                time_shift=time_shift, reverse=method == "adam")
    if tuple(parameters) != obj.names:
        raise ValueError(f"fit: the parameters {tuple(parameters)} differ from the prepared objective's {obj.names}")
    targets = targets_of(obj, windowed)
    if obj.plan is not None:
        note(obj.plan.describe())
    beyond = 0.0  # how many gradient horizons the window spans, where it spans more than one
    if horizon and obj.segment_steps is None:
        lam, steps = gradient_horizon(case.override(dict(parameters)))
        note(horizon_note(obj.n_steps, lam, steps))
        beyond = obj.n_steps / steps if obj.n_steps > steps else 0.0
    fast = case.solver.compile.cpu_ynn_fusions
    jacobian = jit(_model_and_jacobian(obj), ynn_fusions=fast)
    log = _Log(obj.names, case.name if progress else None, iterations, on_iteration)
    theta = jnp.log(jnp.asarray([parameters[n] for n in obj.names], obj.dtype))
    try:
        if method == "adam":
            value_and_grad = compiled_once(obj, "value_and_grad", jit(jax.value_and_grad(obj.loss, has_aux=True),
                                                                      ynn_fusions=fast),
                                           (theta, targets), compile_limit, "the gradient")
            compile_seconds = _time.perf_counter() - t0
            best, converged, message = _adam(value_and_grad, targets, theta, optimizer or default_optimizer(), log,
                                             iterations, xtol, patience)
        else:
            readings = compiled_once(obj, "readings", jit(obj.readings, ynn_fusions=fast),
                                     (theta, jnp.zeros((), obj.dtype)), compile_limit, "the forward run")
            shift = 0.0
            if obj.shifts is not None:  # the start's shift: the best on the grid
                forward = compiled_once(obj, "loss", jit(obj.loss, ynn_fusions=fast), (theta, targets),
                                        compile_limit, "the forward run")
                shift = _refined_shift(obj, forward(theta, targets)[1])
            jac = compiled_once(obj, "jacobian", jacobian, (theta, jnp.zeros((), obj.dtype)), compile_limit,
                                "the Jacobian")
            compile_seconds = _time.perf_counter() - t0
            best, converged, message = _gauss_newton(obj, readings, jac, targets, theta, shift, log, iterations,
                                                     xtol)
    finally:
        log.close()
    if best is None:
        raise ValueError(f"fit: {message}")
    best_loss, theta, aux, best_k = best
    losses = log.history["loss"]
    # small steps, no progress: an exploding Jacobian, not a minimum (unless an earlier stage's fit is the start)
    if beyond and not from_stage and best_loss > 0.9 * losses[0]:
        converged, message = False, (f"stalled after {len(losses)} iterations: the loss did not fall "
                                     f"({losses[0]:.4g} -> {best_loss:.4g}) over a window {beyond:.1f} times the "
                                     "gradient horizon, where the exact derivative follows particle-scale sensitivity "
                                     "(the notes say what to change)")
    if 0 <= best_k < len(losses) - 1:
        message += f"; the result is the lowest loss seen, {best_loss:.4g} at iteration {best_k}"
    values = {n: float(jnp.exp(theta[i])) for i, n in enumerate(obj.names)}
    shift = 0.0 if obj.shifts is None else (_refined_shift(obj, aux) if aux.grid is not None else float(aux.shift))
    if uncertainty:
        jac = compiled_once(obj, "jacobian", jacobian, (theta, aux.shift), compile_limit, "the Jacobian")
        (d_theta, d_shift), at = jac(theta, jnp.asarray(shift, obj.dtype))
    else:
        at = aux.model
    at = {k: np.asarray(v, float) for k, v in at.items()}
    offsets = {k: float(np.nanmean(windowed.values[k] - at[k])) if obj.fit_offset else 0.0 for k in at}
    known = offset if isinstance(offset, dict) else {}
    result = FitResult(values, dict(parameters), {k: np.asarray(v) for k, v in log.history.items()}, converged,
                       message, compile_seconds, 0.0, {k: at[k] + offsets[k] for k in at}, windowed.time,
                       offsets={k: offsets[k] + known.get(k, 0.0) for k in at},
                       time_shift=float(shift) if obj.shifts is not None else None, notes=tuple(notes))
    if uncertainty:
        _add_uncertainty(result, obj, windowed, targets, aux, d_theta, d_shift, at, offsets, shift)
    result.wall_seconds = _time.perf_counter() - t0
    return result


def check_continuation(continuation, prepared) -> tuple:
    """The continuation's fractions (empty: none), checked before anything compiles."""
    if continuation is None:
        return ()
    try:
        stages = tuple(float(f) for f in continuation)
    except (TypeError, ValueError):
        stages = None
    if not stages or not all(0 < f < 1 for f in stages) or any(b <= a for a, b in zip(stages, stages[1:])):
        raise ValueError(f"fit: continuation = {continuation!r} must be fractions of the window, increasing, each "
                         "in (0, 1), e.g. (0.5,): the whole window is the last stage")
    if prepared is not None:
        raise ValueError("fit: continuation fits shorter windows first, which a prepared objective (one window) "
                         "cannot: give one or the other")
    return stages


class _Log:
    """A fit's history, its progress bar and the caller's per-iteration hook."""

    def __init__(self, names, bar_name, iterations, on_iteration):
        self.names, self.on_iteration = names, on_iteration
        self.history = {"loss": [], **{n: [] for n in names}, **{f"gradient:{n}": [] for n in names}}
        self.bar = None
        if bar_name is not None:
            from .progress import FitProgress
            self.bar = FitProgress(bar_name, iterations)

    def record(self, k, theta, loss, grad):
        self.history["loss"].append(float(loss))
        for i, n in enumerate(self.names):
            self.history[n].append(float(jnp.exp(theta[i])))
            self.history[f"gradient:{n}"].append(float(grad[i]))
        values = {n: self.history[n][-1] for n in self.names}
        if self.bar is not None:
            self.bar.advance(values, float(loss))
        if self.on_iteration is not None:
            self.on_iteration(k, values, float(loss))

    def failed(self, k, theta) -> str:
        values = ", ".join(f"{n} = {float(jnp.exp(theta[i])):.6g}" for i, n in enumerate(self.names))
        return (f"iteration {k}: the forward run at {values} failed (non-finite state or loss, neighbour "
                "overflow or pressure solve not converged); kept the good parameters of lowest loss")

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _model_and_jacobian(obj: Objective):
    """(theta, shift) -> ((d model / d theta, d model / d shift), model), each by probe: forward mode."""
    def with_value(theta, shift):
        r, _ = obj.readings(theta, shift)
        return r, r

    def model_and_jacobian(theta, shift):
        jac, at = jax.jacfwd(with_value, argnums=(0, 1), has_aux=True)(theta, shift)
        return ({k: v[0] for k, v in jac.items()}, {k: v[1] for k, v in jac.items()}), at
    return model_and_jacobian


def _adam(value_and_grad, targets, theta, optimizer, log: _Log, iterations, xtol, patience):
    """The optax loop. Returns (best, converged, message), best = (loss, theta, Aux, iteration)."""
    import optax
    best, converged, message = None, False, f"stopped after {iterations} iterations (not converged)"
    opt_state, quiet = optimizer.init(theta), 0
    for k in range(iterations):
        (loss, aux), grad = value_and_grad(theta, targets)
        if bool(aux.bad) or not bool(jnp.isfinite(loss)) or not bool(jnp.all(jnp.isfinite(grad))):
            return best, False, log.failed(k, theta)
        if best is None or float(loss) < best[0]:
            best = (float(loss), theta, aux, k)
        log.record(k, theta, loss, grad)
        updates, opt_state = optimizer.update(grad, opt_state, theta)
        new = optax.apply_updates(theta, updates)
        quiet = quiet + 1 if float(jnp.max(jnp.abs(new - theta))) < xtol else 0
        theta = new
        if quiet >= patience:
            converged, message = _settled(log.history, k, xtol)
            break
    return best, converged, message


def _gauss_newton(obj: Objective, readings, jacobian, targets, theta, shift, log: _Log, iterations, xtol):
    """Levenberg-Marquardt on (theta, shift where fitted), the offsets projected out: a step is
    taken only where it lowers the loss, the damping raised until one does. Returns (best,
    converged, message)."""
    lo, hi = (obj.shifts[0], obj.shifts[-1]) if obj.shifts is not None else (0.0, 0.0)
    p = len(obj.names)

    def evaluate(theta, shift):
        at, bad = readings(theta, jnp.asarray(shift, obj.dtype))
        loss, offsets = _misfit(obj, targets, at)
        return loss, Aux(at, bad, shift, offsets, None)
    best, message = None, f"stopped after {iterations} iterations (not converged)"
    loss, aux = evaluate(theta, shift)
    damping = 1e-3
    for k in range(iterations):
        if bool(aux.bad) or not np.isfinite(loss):
            return best, False, log.failed(k, theta)
        if best is None or loss < best[0]:
            best = (loss, theta, aux, k)
        (d_theta, d_shift), _ = jacobian(theta, jnp.asarray(aux.shift, obj.dtype))
        g, h = _normal_equations(obj, targets, aux, d_theta, d_shift if obj.shifts is not None else None)
        log.record(k, theta, loss, g)
        for _ in range(10):
            delta = -np.linalg.solve(h + damping * np.diag(np.diag(h)) + 1e-12 * np.eye(len(g)), g)
            trial = theta + jnp.asarray(delta[:p], obj.dtype)
            trial_shift = float(np.clip(aux.shift + delta[p], lo, hi)) if obj.shifts is not None else 0.0
            trial_loss, trial_aux = evaluate(trial, trial_shift)
            if not bool(trial_aux.bad) and np.isfinite(trial_loss) and trial_loss <= loss:
                theta, loss, aux, damping = trial, trial_loss, trial_aux, max(damping / 3, 1e-9)
                break
            damping *= 4
        else:
            return best, True, f"converged after {k + 1} iterations (no Gauss-Newton step lowers the loss)"
        if float(np.max(np.abs(delta[:p]))) < xtol and (obj.shifts is None or abs(delta[p]) < 0.01 * obj.dt):
            if loss < best[0]:
                best = (loss, theta, aux, k + 1)
            return best, True, f"converged after {k + 1} iterations (relative steps below {xtol})"
    return best, False, message


def _misfit(obj: Objective, targets, at):
    """The loss of model readings `at` (numpy, float64) and the profiled offsets."""
    total, offsets = 0.0, {}
    for k, target in targets.items():
        on = obj.used[k]
        diff = (np.asarray(target, float) - np.asarray(at[k], float))[on]
        offsets[k] = float(diff.mean()) if obj.fit_offset else 0.0
        total += float(np.sum((diff - offsets[k]) ** 2)) / obj.norms[k]
    return total, offsets


def _add_uncertainty(result: FitResult, obj, windowed, targets, aux, d_theta, d_shift, at, offsets, shift):
    """Standard errors and correlation into `result`, and what they cannot vouch for into its message."""
    values = result.parameters
    u = _uncertainty(obj, windowed, values, d_theta, d_shift, at, offsets, shift)
    result.uncertainty = dict(zip(u.names, (float(x) for x in u.standard_errors)))
    result.correlation, result.estimated, result.noise = u.correlation, u.names, u.noise
    if u.message:
        result.message += f"; {u.message}"
    # the standard errors hold at a minimum: say how far one Gauss-Newton step would still go
    g, h = _normal_equations(obj, targets, aux, d_theta)
    try:
        step = -np.linalg.solve(h, g)
    except np.linalg.LinAlgError:
        return
    far = [(n, values[n] * step[i], abs(values[n] * step[i]) / result.uncertainty[n])
           for i, n in enumerate(obj.names) if 0 < result.uncertainty[n] < abs(values[n] * step[i])]
    if far:
        result.message += ("; not at the loss's minimum yet: a Gauss-Newton step would move " +
                           ", ".join(f"{n} by {d:+.3g} ({k:.1f} standard errors)" for n, d, k in far) +
                           " (more iterations, or method='gauss-newton')")


def _settled(history, k, xtol):
    if history["loss"][-1] < history["loss"][0] or k == 0:
        return True, f"converged after {k + 1} iterations (relative steps below {xtol})"
    # small steps without any progress: noise, not a minimum
    return False, (f"stalled after {k + 1} iterations: the steps fell below {xtol} but the loss did not fall "
                   f"({history['loss'][0]:.4g} -> {history['loss'][-1]:.4g}); the gradient is not informative over "
                   "this window (shorten it, or use segment_steps: docs/calibration.md)")


def _normal_equations(obj: Objective, targets, aux: Aux, d_theta, d_shift=None):
    """Gauss-Newton's gradient g and matrix H of the loss in theta (and the shift, where given),
    the offsets profiled out (each probe's Jacobian less its mean where they are fitted)."""
    g = h = 0.0
    for k, target in targets.items():
        on = obj.used[k]
        r = (np.asarray(aux.model[k], float) + float(aux.offsets[k]) - np.asarray(target, float))[on]
        jk = np.asarray(d_theta[k], float)[on]
        if d_shift is not None:
            jk = np.concatenate([jk, np.asarray(d_shift[k], float)[on][:, None]], axis=1)
        if obj.fit_offset:
            jk = jk - jk.mean(0)
        w = 1.0 / obj.norms[k]
        g = g + 2 * w * jk.T @ r
        h = h + 2 * w * jk.T @ jk
    return g, h


def _refined_shift(obj: Objective, aux: Aux) -> float:
    """The best grid shift refined by the parabola through it and its neighbours."""
    grid, s = np.asarray(aux.grid, float), obj.shifts
    j = int(np.argmin(grid))
    if 0 < j < len(grid) - 1:
        a, b, c = grid[j - 1: j + 2]
        curvature = a - 2 * b + c
        if curvature > 0:
            return float(s[j] + 0.5 * (a - c) / curvature * (s[1] - s[0]))
    return float(s[j])


def _uncertainty(obj, windowed, values, d_theta, d_shift, at, offsets, shift) -> Uncertainty:
    """Gauss-Newton standard errors of the parameters (value units), the shift and the offsets."""
    probes = list(at)
    names = list(obj.names) + (["time_shift"] if obj.shifts is not None else []) + \
        ([f"offset:{k}" for k in probes] if obj.fit_offset else [])
    estimates = [values[n] for n in obj.names] + ([shift] if obj.shifts is not None else []) + \
        ([offsets[k] for k in probes] if obj.fit_offset else [])
    rows, residuals, which = [], [], []
    for i, k in enumerate(probes):
        on = np.isfinite(windowed.values[k])
        cols = [np.asarray(d_theta[k], float)[on] / np.asarray([values[n] for n in obj.names])]
        if obj.shifts is not None:
            cols.append(np.asarray(d_shift[k], float)[on][:, None])
        if obj.fit_offset:
            cols.append(np.eye(len(probes))[i][None, :].repeat(on.sum(), 0))
        rows.append(np.concatenate(cols, axis=1))
        residuals.append(at[k][on] + offsets[k] - windowed.values[k][on])
        which.append(np.full(on.sum(), i))
    return gauss_newton(names, estimates, np.concatenate(rows), np.concatenate(residuals), np.concatenate(which),
                        probes)


def write(path, result: FitResult, case: Case, data: ProbeData):
    """fit.h5: /config (the fitted case as TOML), /history/*, /data/*, /model/*, /uncertainty/*
    (one standard error per estimate, in its unit), /correlation (attribute `names`),
    /offset/<probe>, attributes (messages, notes, start and fitted values, time shift)."""
    with h5py.File(path, "w") as f:
        write_config(f, result.case(case))
        f.attrs["converged"] = result.converged
        f.attrs["message"] = result.message
        f.attrs["data_source"] = data.source
        f.attrs["notes"] = "\n".join(result.notes)
        if result.time_shift is not None:
            f.attrs["time_shift"] = result.time_shift
        for n in result.parameters:
            f.attrs[f"start:{n}"] = result.start[n]
            f.attrs[f"fitted:{n}"] = result.parameters[n]
        h = f.create_group("history")
        for k, v in result.history.items():
            h.create_dataset(k.replace("/", "_"), data=v)
        d = f.create_group("data")
        d.create_dataset("time", data=data.time)
        m = f.create_group("model")
        m.create_dataset("time", data=data.time if result.time is None else result.time)
        for k, v in data.values.items():
            d.create_dataset(k, data=v)
            m.create_dataset(k, data=result.model[k])
        o = f.create_group("offset")
        for k, v in result.offsets.items():
            o.create_dataset(k, data=v)
        u = f.create_group("uncertainty")
        for k, v in result.uncertainty.items():
            u.create_dataset(k, data=v)
        if result.correlation is not None and len(result.estimated) > 1:
            f.create_dataset("correlation", data=result.correlation).attrs["names"] = list(result.estimated)


def parameter_starts(items):
    """NAME=START pairs into {"section.field": start}; short names (surface_tension) allowed."""
    short = {k.rpartition(".")[2]: k for k in TRACED}
    out = {}
    for item in items:
        name, eq, value = item.partition("=")
        name = name.strip()
        full = name if name in TRACED else short.get(name)
        if not eq or full is None:
            raise ValueError(f"--param: {item!r} must be NAME=START with NAME one of {', '.join(TRACED)} "
                           f"(or the part after the dot)")
        try:
            out[full] = float(value)
        except ValueError:
            raise ValueError(f"--param: {item!r}: the start value {value!r} is not a number") from None
    return out
