"""What a fit's standard errors and memory guard are worth, measured on twin data:

    .venv/bin/python benchmarks/fit_uncertainty.py [--sections coverage,two,tank,memory,methods] [--seeds 40]

coverage: drop-coarse-2d (float64, its 40-step window), the column probe with Gaussian noise of 5%
  of its peak-to-peak spread, `--seeds` records; Gauss-Newton from 0.1 N/m, one objective reused.
  Reported: how often the 1- and 2-standard-error intervals hold the truth (0.0728 N/m), and the
  scatter of the fitted values against the mean standard error.
two: two parameters from one drop record (a whole mode-2 period, 150 steps, nu = 1e-4 m^2/s):
  sigma with viscosity, and sigma with density (no gravity: only sigma / rho matters, so the data
  cannot tell them apart).
tank: parametric-2d at l0 = 0.04 m (dt 2 ms, float64), 3 s of the side column with 5% noise: the heave
  amplitude with the viscosity (nu = 1e-4 m^2/s), a damping-related pair.
memory: the gradient's memory estimate (gradient_memory.plan) against what XLA reports after
  compiling, for drop-2d windows, and the plan for the 1 s (4,000-step) window of drop-2d.
methods: Gauss-Newton against Adam on the noise-free twin from 0.2 and 0.03 N/m.
Writes benchmarks/results/fit_uncertainty.md.
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))

from jaxmps import calibrate, casefile, cases, gradient_memory  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402

TRUE_SIGMA = 0.0728


def twin(case, probe, noise, seed):
    res = Simulation(case).run(t_end=case.time.t_end, throw=True)
    truth = np.asarray(res.probes[probe], float)
    rng = np.random.default_rng(seed)
    return res.time, truth, truth + noise * np.ptp(truth) * rng.standard_normal(truth.shape)


def coverage(seeds):
    case = cases.get("drop-coarse-2d")
    t, truth, _ = twin(case, "column", 0.0, 0)
    start = {"fluid.surface_tension": 0.1}
    prepared = calibrate.objective(case, calibrate.data_from_arrays(t, {"column": truth}), start, reverse=False)
    values, errors, walls, iters = [], [], [], []
    for seed in range(seeds):
        noisy = truth + 0.05 * np.ptp(truth) * np.random.default_rng(seed).standard_normal(truth.shape)
        t0 = time.perf_counter()
        r = calibrate.fit(case, calibrate.data_from_arrays(t, {"column": noisy}), start, horizon=False,
                          prepared=prepared)
        walls.append(time.perf_counter() - t0)
        values.append(r.parameters["fluid.surface_tension"])
        errors.append(r.uncertainty["fluid.surface_tension"])
        iters.append(len(r.history["loss"]))
    v, se = np.asarray(values), np.asarray(errors)
    z = np.abs(v - TRUE_SIGMA) / se
    return ["| seeds | within 1 SE | within 2 SE | fitted mean [N/m] | scatter (std) | mean SE | scatter / SE | "
            "iterations (median) | wall per fit (median, after the first) |", "|---|---|---|---|---|---|---|---|---|",
            f"| {seeds} | {int((z < 1).sum())} ({100 * (z < 1).mean():.0f}%; 68% expected) | {int((z < 2).sum())} "
            f"({100 * (z < 2).mean():.0f}%; 95% expected) | {v.mean():.5f} | {v.std(ddof=1):.2g} | {se.mean():.2g} | "
            f"{v.std(ddof=1) / se.mean():.2f} | {int(np.median(iters))} | {np.median(walls[1:]):.2f} s |"]


def _row(label, truth, r, wall):
    cells = []
    for n, v in r.parameters.items():
        se = r.uncertainty.get(n, np.nan)
        z = abs(v - truth[n]) / se if se and np.isfinite(se) else np.nan
        cells.append(f"{n.rpartition('.')[2]} = {v:.4g} +- {se:.2g} (truth {truth[n]:.4g}, {z:.1f} SE)")
    corr = r.correlation[0, 1] if r.correlation is not None and r.correlation.shape == (2, 2) else np.nan
    return f"| {label} | {'; '.join(cells)} | {corr:+.3f} | {len(r.history['loss'])} | {wall:.0f} s | {r.message} |"


def two(seeds=2):
    lines = ["| record | fitted (one standard error) | correlation | iterations | wall | message |",
             "|---|---|---|---|---|---|"]
    nu = 1e-4
    case = casefile.apply_sets(cases.get("drop-coarse-2d"), ["time.t_end=0.3", f"fluid.viscosity={nu}"])
    for seed in range(seeds):
        t, _, noisy = twin(case, "column", 0.05, seed)
        data = calibrate.data_from_arrays(t, {"column": noisy})
        for start in ({"fluid.surface_tension": 0.1, "fluid.viscosity": 2 * nu},
                      {"fluid.surface_tension": 0.1, "fluid.density": 800.0}):
            t0 = time.perf_counter()
            r = calibrate.fit(case, data, start, horizon=False)
            truth = {"fluid.surface_tension": TRUE_SIGMA, "fluid.viscosity": nu, "fluid.density": 1000.0}
            lines.append(_row(f"drop-coarse-2d, 150 steps, seed {seed}", truth, r, time.perf_counter() - t0))
    return lines


def tank(seeds=3):
    lines = ["| record | fitted (one standard error) | correlation | iterations | wall | message |",
             "|---|---|---|---|---|---|"]
    nu = 1e-4
    case = casefile.apply_sets(cases.get("parametric-2d"),
                               ["scene.l0=0.04", "time.t_end=3.0", f"fluid.viscosity={nu}", 'solver.compile.precision="float64"',
                                "solver.pressure.cg_tol=1e-10"])
    a = case.motion.heave_amplitude
    for seed in range(seeds):
        t, _, noisy = twin(case, "side-column", 0.05, seed)
        t0 = time.perf_counter()
        r = calibrate.fit(case, calibrate.data_from_arrays(t, {"side-column": noisy}),
                          {"motion.heave_amplitude": 1.3 * a, "fluid.viscosity": 3 * nu}, horizon=False)
        lines.append(_row(f"parametric-2d l0 = 0.04 m, 3 s, seed {seed}",
                          {"motion.heave_amplitude": a, "fluid.viscosity": nu}, r, time.perf_counter() - t0))
    return lines


def memory():
    import jax
    import jax.numpy as jnp
    lines = ["| scene, window | checkpoint_every | estimate | XLA temporaries | estimate / XLA |", "|---|---|---|---|---|"]
    case = cases.get("drop-2d")
    sim = Simulation(case)
    params = sim.params()
    for n, ck in ((100, None), (100, 10), (400, (40, 6))):
        plan = gradient_memory.plan(sim, n, checkpoint_every=ck, memory_limit=1e12)

        def loss(p):
            return sum(jnp.sum(v ** 2) for v in sim.rollout(p, n, checkpoint_every=ck).probes.values())
        xla = jax.jit(jax.grad(loss)).lower(params).compile().memory_analysis().temp_size_in_bytes
        lines.append(f"| drop-2d, {n} steps | {ck} | {gradient_memory.size(plan.estimate_bytes)} | "
                     f"{gradient_memory.size(xla)} | {plan.estimate_bytes / xla:.2f} |")
    full = gradient_memory.plan(sim, 4000, memory_limit=1e12, checkpoint_every=None)
    chosen = gradient_memory.plan(sim, 4000)
    lam, horizon = calibrate.gradient_horizon(case)
    lines += ["", f"drop-2d's own 1 s (4,000 steps): without checkpoints {gradient_memory.size(full.estimate_bytes)} "
              f"(XLA's out-of-memory message asked for 47.5 GB); the plan: {chosen.describe()}. Its gradient horizon: "
              f"tangent growth {lam:.4f} per step, e^10 over {horizon:.0f} steps."]
    return lines


def methods():
    case = cases.get("drop-coarse-2d")
    t, truth, _ = twin(case, "column", 0.0, 0)
    data = calibrate.data_from_arrays(t, {"column": truth})
    lines = ["| method | start [N/m] | fitted [N/m] | error | iterations | compile | wall |", "|---|---|---|---|---|---|---|"]
    for method, iterations in (("gauss-newton", 40), ("adam", 60)):
        for start in (0.2, 0.03):
            r = calibrate.fit(case, data, {"fluid.surface_tension": start}, method=method, iterations=iterations,
                              horizon=False)
            s = r.parameters["fluid.surface_tension"]
            lines.append(f"| {method} | {start} | {s:.5g} | {100 * (s / TRUE_SIGMA - 1):+.2f}% | "
                         f"{len(r.history['loss'])} | {r.compile_seconds:.1f} s | {r.wall_seconds:.1f} s |")
    return lines


SECTIONS = {"coverage": ("Coverage of the standard error (noisy twin records)", coverage),
            "two": ("Two parameters from one drop record", two),
            "tank": ("A damping-related pair from a tank's wave record", tank),
            "memory": ("The gradient's memory: estimate against XLA", memory),
            "methods": ("Gauss-Newton against Adam (noise-free twin, drop-coarse-2d, 40 steps)", methods)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", default=",".join(SECTIONS))
    ap.add_argument("--seeds", type=int, default=40)
    args = ap.parse_args()
    out = [f"# {__doc__.splitlines()[0]}", "", f"`benchmarks/fit_uncertainty.py --sections {args.sections}` "
           f"(seeds {args.seeds}) on {platform.processor() or platform.machine()}, "
           f"{platform.python_version()}; twin data throughout (the truth is known).", ""]
    for name in args.sections.split(","):
        title, fn = SECTIONS[name]
        t0 = time.perf_counter()
        lines = fn(args.seeds) if name == "coverage" else fn()
        out += [f"## {title}", "", *lines, "", f"({time.perf_counter() - t0:.0f} s)", ""]
        print("\n".join(out[-len(lines) - 4:]), flush=True)
    path = HERE / "results" / "fit_uncertainty.md"
    path.write_text("\n".join(out))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
