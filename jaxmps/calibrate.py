"""Fitting traced model parameters (the surface-tension coefficient first) to probe records by
gradients through the whole run.

    data = calibrate.load_data("probe.csv", probe="side")        # or a run's run.h5, or arrays
    result = calibrate.fit(case, data, {"fluid.surface_tension": 0.03})
    result.parameters, result.history["loss"]

The loss is the sum over the data's probes of mean((model - data)^2) / var(data) over the fit
window, the model's readings interpolated linearly to the data's times. Parameters are
optimised as theta = log(value) (they are all positive quantities: a coefficient, an amplitude,
a frequency), which keeps them positive and makes the step sizes relative; the optimiser is
an optax GradientTransformation (Adam by default). Gradients come from `rollout.rollout`:
reverse mode through the scan and, by its adjoint, through each pressure solve.

Long horizons: the tangent of the particle dynamics grows like e^(lambda k) over k steps
(lambda measured per scene in docs/calibration.md), so the exact gradient of a long window is
dominated by particle-scale sensitivity and stops pointing at the minimum. `segment_steps`
truncates the gradient into short segments (each segment's start held as given), and
`window` picks the part of the record to fit.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import time as _time
from pathlib import Path
from typing import Callable, NamedTuple

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from .case import Case
from .compile import jit
from .io import write_config
from .neighbors import allocate
from .params import CASE_FIELDS
from .simulation import Simulation
from .step import stepper
from .sweep import TRACED

SMOOTH_PROBE_KINDS = ("wave-column", "pressure", "fluid-pressure")


class ProbeData(NamedTuple):
    """Measured probe records on one time axis."""

    time: np.ndarray  # (T,) s, increasing
    values: dict  # probe name -> (T,)
    source: str = "arrays"


def data_from_arrays(time, values: dict, source: str = "arrays") -> ProbeData:
    t = np.asarray(time, float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"data: time must be a 1-D, finite, strictly increasing array of >= 2 values "
                         f"(got shape {t.shape}) in {source}")
    if not values:
        raise ValueError(f"data: no probe records in {source}")
    out = {}
    for name, v in values.items():
        v = np.asarray(v, float)
        if v.shape != t.shape:
            raise ValueError(f"data: probe {name!r} has shape {v.shape}, the time axis {t.shape} in {source}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"data: probe {name!r} holds non-finite values in {source}")
        out[name] = v
    return ProbeData(t, out, source)


def load_data(path, probe: str | None = None) -> ProbeData:
    """Probe records from a file: a CSV whose first column is t (s) and whose other columns are
    probes (header names; a single column named `eta` or unnamed takes the name `probe`), '#'
    lines skipped; or a run file (run.h5: /probes/time and /probes/<name>; `probe` picks one).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"data: {str(path)!r} is not a file")
    if path.suffix in (".h5", ".hdf5"):
        with h5py.File(path, "r") as f:
            if "probes" not in f or "time" not in f["probes"]:
                raise ValueError(f"data: {path} has no /probes/time: it is not a jaxmps run file")
            names = [n for n in f["probes"] if n != "time"]
            if probe is not None:
                if probe not in names:
                    raise ValueError(f"data: probe {probe!r} is not in {path}; it holds {', '.join(names)}")
                names = [probe]
            return data_from_arrays(f["probes/time"][:], {n: f["probes"][n][:] for n in names}, str(path))
    rows = [r for r in csv.reader(line for line in path.read_text().splitlines()
                                  if line.strip() and not line.lstrip().startswith("#"))]
    if not rows:
        raise ValueError(f"data: {path} holds no rows")
    header = None
    try:
        [float(x) for x in rows[0]]
    except ValueError:
        header, rows = [h.strip() for h in rows[0]], rows[1:]
    try:
        table = np.asarray([[float(x) for x in r] for r in rows], float)
    except ValueError as e:
        raise ValueError(f"data: {path}: every row after the header must be numbers ({e})") from None
    if table.ndim != 2 or table.shape[1] < 2:
        raise ValueError(f"data: {path} must have a time column and at least one probe column")
    names = header[1:] if header else ["eta"] * (table.shape[1] - 1)
    if len(names) == 1 and names[0] in ("eta", ""):
        if probe is None:
            raise ValueError(f"data: {path} has one unnamed (eta) column: say which probe it is (probe=NAME, "
                             "or name the column in the header)")
        names = [probe]
    values = {n: table[:, i + 1] for i, n in enumerate(names)}
    if probe is not None and len(names) > 1:
        if probe not in values:
            raise ValueError(f"data: probe {probe!r} is not a column of {path}; columns: {', '.join(names)}")
        values = {probe: values[probe]}
    return data_from_arrays(table[:, 0], values, str(path))


@dataclasses.dataclass
class FitResult:
    parameters: dict  # name -> fitted value
    start: dict  # name -> start value
    history: dict  # "loss" (K,), each parameter (K,), "gradient:<name>" (K,) d loss / d log value
    converged: bool
    message: str
    compile_seconds: float
    wall_seconds: float
    model: dict  # probe name -> (T,) the fitted model's readings at the data times

    def case(self, case: Case) -> Case:
        """`case` with the fitted values."""
        return case.override(self.parameters)


class Objective(NamedTuple):
    """What `objective` builds: loss(theta) -> (loss, model readings at data times)."""

    loss: Callable
    names: tuple
    theta0: object  # (P,) log start values
    n_steps: int
    data: ProbeData  # the windowed data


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


def objective(case: Case, data: ProbeData, parameters: dict, *, window=None, segment_steps=None,
              checkpoint_every=None) -> Objective:
    """The loss as a pure function of theta = log(parameter values), ready for jax.grad."""
    check_parameters(case, parameters)
    check_data(case, data)
    case = case.override(dict(parameters))  # compiles what the start values need (surface tension on)
    t = data.time
    lo, hi = (t[0], t[-1]) if window is None else (float(window[0]), float(window[1]))
    keep = (t >= lo) & (t <= hi)
    if keep.sum() < 2:
        raise ValueError(f"fit: window [{lo}, {hi}] s holds {int(keep.sum())} data points of {data.source} "
                         f"(its time axis runs {t[0]}..{t[-1]} s); it needs at least 2")
    if lo < 0:
        raise ValueError(f"fit: window starts at {lo} s; the model starts at t = 0")
    windowed = ProbeData(t[keep], {k: v[keep] for k, v in data.values.items()}, data.source)
    dt = case.time.dt
    n_steps = int(math.ceil(windowed.time[-1] / dt - 1e-9))

    sim = Simulation(case, probes=list(data.values))
    model = sim.model
    state0 = sim.initial_state()
    dtype = model.solver.dtype
    names = tuple(parameters)
    base = sim.params()
    t_model = jnp.arange(n_steps + 1, dtype=dtype) * dt
    t_data = jnp.asarray(windowed.time, dtype)
    targets = {k: jnp.asarray(v, dtype) for k, v in windowed.values.items()}
    scales = {k: float(np.var(v)) or 1.0 for k, v in windowed.values.items()}
    initial = {p.name: p.reading(state0) for p in sim.probes}

    def loss(theta):
        params = base._replace(**{CASE_FIELDS[n]: jnp.exp(theta[i]) for i, n in enumerate(names)})
        out = sim.rollout(params, n_steps, checkpoint_every=checkpoint_every, segment_steps=segment_steps)
        total = 0.0
        at_data = {}
        for name, target in targets.items():
            series = jnp.concatenate([initial[name][None], out.probes[name]])
            at_data[name] = jnp.interp(t_data, t_model, series)
            total = total + jnp.mean((at_data[name] - target) ** 2) / scales[name]
        return total, (at_data, ~out.ok)

    theta0 = jnp.log(jnp.asarray([parameters[n] for n in names], dtype))
    return Objective(loss, names, theta0, n_steps, windowed)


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


def fit(case: Case, data: ProbeData, parameters: dict, *, iterations: int = 40, optimizer=None,
        window=None, segment_steps: int | None = None, checkpoint_every: int | None = None,
        xtol: float = 1e-3, patience: int = 3, on_iteration: Callable | None = None) -> FitResult:
    """Fit `parameters` ({"fluid.surface_tension": start, ...}) of `case` to `data`.

    optimizer: an optax GradientTransformation on theta = log(value); default
      `default_optimizer()` (clipped Adam, 10% relative steps decaying by 3% per iteration).
    Stops after `iterations`, or once every theta moved less than `xtol` (relative change of
    the value) in `patience` consecutive iterations, or with a message when a forward run fails.
    Returns the parameters (and model) of the lowest loss seen, not the last iterate: a loss of
    a particle run is piecewise smooth (surface flags switch as a parameter moves), so near the
    minimum its pathwise gradient can point the optimiser uphill for a while (docs/calibration.md).
    on_iteration(k, values, loss) is called each iteration (a progress bar, a log)."""
    import optax
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"fit: iterations = {iterations!r} must be an integer >= 1")
    obj = objective(case, data, parameters, window=window, segment_steps=segment_steps,
                    checkpoint_every=checkpoint_every)
    if optimizer is None:
        optimizer = default_optimizer()
    value_and_grad = jit(jax.value_and_grad(obj.loss, has_aux=True),
                         ynn_fusions=case.solver.compile.cpu_ynn_fusions)
    theta = obj.theta0
    opt_state = optimizer.init(theta)
    history = {"loss": [], **{n: [] for n in obj.names}, **{f"gradient:{n}": [] for n in obj.names}}
    t0 = _time.perf_counter()
    (loss, (model, bad)), grad = value_and_grad(theta)
    jax.block_until_ready(grad)
    compile_seconds = _time.perf_counter() - t0
    converged, message, quiet = False, f"stopped after {iterations} iterations (not converged)", 0
    best = (theta, model, np.inf, -1)  # the lowest loss seen: theta, model, loss, iteration
    for k in range(iterations):
        if k:
            (loss, (model, bad)), grad = value_and_grad(theta)
        if bool(bad) or not bool(jnp.isfinite(loss)) or not bool(jnp.all(jnp.isfinite(grad))):
            values = ", ".join(f"{n} = {float(jnp.exp(theta[i])):.6g}" for i, n in enumerate(obj.names))
            message = (f"iteration {k}: the forward run at {values} failed (non-finite state or loss, neighbour "
                       "overflow or pressure solve not converged); kept the good parameters of lowest loss")
            break
        if float(loss) < best[2]:
            best = (theta, model, float(loss), k)
        history["loss"].append(float(loss))
        for i, n in enumerate(obj.names):
            history[n].append(float(jnp.exp(theta[i])))
            history[f"gradient:{n}"].append(float(grad[i]))
        if on_iteration is not None:
            on_iteration(k, {n: history[n][-1] for n in obj.names}, float(loss))
        updates, opt_state = optimizer.update(grad, opt_state, theta)
        new = optax.apply_updates(theta, updates)
        quiet = quiet + 1 if float(jnp.max(jnp.abs(new - theta))) < xtol else 0
        theta = new
        if quiet >= patience:
            if history["loss"][-1] < history["loss"][0] or k == 0:
                converged, message = True, f"converged after {k + 1} iterations (relative steps below {xtol})"
            else:  # small steps without any progress: noise, not a minimum
                message = (f"stalled after {k + 1} iterations: the steps fell below {xtol} but the loss did not "
                           f"fall ({history['loss'][0]:.4g} -> {history['loss'][-1]:.4g}); the gradient is not "
                           "informative over this window (shorten it, or use segment_steps: docs/calibration.md)")
            break
    theta, model, best_loss, best_k = best
    if 0 <= best_k < len(history["loss"]) - 1:
        message += f"; the result is the lowest loss seen, {best_loss:.4g} at iteration {best_k}"
    return FitResult({n: float(jnp.exp(theta[i])) for i, n in enumerate(obj.names)}, dict(parameters),
                     {k: np.asarray(v) for k, v in history.items()}, converged, message, compile_seconds,
                     _time.perf_counter() - t0, {k: np.asarray(v) for k, v in model.items()})


def write(path, result: FitResult, case: Case, data: ProbeData):
    """fit.h5: /config (the fitted case as TOML), /history/*, /data/*, /model/*, attributes."""
    with h5py.File(path, "w") as f:
        write_config(f, result.case(case))
        f.attrs["converged"] = result.converged
        f.attrs["message"] = result.message
        f.attrs["data_source"] = data.source
        for n in result.parameters:
            f.attrs[f"start:{n}"] = result.start[n]
            f.attrs[f"fitted:{n}"] = result.parameters[n]
        h = f.create_group("history")
        for k, v in result.history.items():
            h.create_dataset(k.replace("/", "_"), data=v)
        d = f.create_group("data")
        d.create_dataset("time", data=data.time)
        m = f.create_group("model")
        for k, v in data.values.items():
            d.create_dataset(k, data=v)
            m.create_dataset(k, data=result.model[k])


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
