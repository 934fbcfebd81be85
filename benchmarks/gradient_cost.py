"""Gradients through a run: their cost, their memory, and how far they stay informative.

    .venv/bin/python benchmarks/gradient_cost.py [--repeats 5] [--quick] [--sections growth,period,drop-window]
        [--set 'solver.method.scheme="stable"' --tag stable]

1. Cost: one reverse-mode gradient of a probe loss against one forward run of the same
   rollout (targeted at <= 3x), plain and rematerialised, after warm-up,
   median of `repeats`, compile time apart: the twin scene (drop-coarse-2d, float64) and the
   2D tank (parametric-2d at l0 = 0.02 m, float32).
2. Memory: the compiled gradient's temporary buffer size (XLA's memory analysis, which is
   what a run's peak adds to its inputs) at two horizons, with and without
   `checkpoint_every`.
3. Where gradients stay informative: the tangent growth rate lambda per scene
   (calibrate.tangent_growth); for the tank with surface tension, the loss against sigma at
   three horizons (twin data at sigma = 0.0728) and |d loss / d log sigma| against the horizon,
   beside the large-scale secant slope between sigma = 0.05 and 0.1.
4. The twin experiment at a larger size: drop-2d at R = 10 l0, fitting sigma from 0.2 N/m.
5. The twin experiment over a whole mode-2 period of drop-coarse-2d (150 steps), exact gradient.
6. The drops' tangent growth over a whole mode-2 period against dt (per step and per second), and
   the twin experiment over two periods.

Writes benchmarks/results/gradient_cost.md and gradient_horizon.png (each section's part in
results/gradient_cost/); `--set` applies assignments to every case and `--tag NAME` writes the files to results/NAME/
(stable/gradient_cost.md, stable/gradient_horizon.png, stable/gradient_cost/growth.md, ...).
"""
from __future__ import annotations

import argparse
import dataclasses
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import variants  # benchmarks/variants.py: these scripts run from this folder
from timing import timed

from jaxmps import calibrate, casefile, cases
from jaxmps.params import of_model  # noqa: E402
from jaxmps.cases import ProbeSpec
from jaxmps.compile import jit
from jaxmps.rollout import rollout
from jaxmps.simulation import Simulation

RESULTS = Path(__file__).parent / "results"
SETS: list = []  # --set: assignments applied to every case of every section (a scheme)


def case_of(name, *sets):
    return casefile.apply_sets(cases.get(name), [*sets, *SETS])


def tank_case(*sets):
    return case_of("parametric-2d", "time.settle=0.0", "fluid.surface_tension=0.0728", *sets)


class Setup:
    def __init__(self, case, probe):
        self.case = case
        setup = case.build()
        scene, self.model, probes = setup.scene, setup.model, setup.probes
        self.sim = Simulation(setup, 100, [probe])
        self.state = setup.start
        self.nbrs = self.sim.model.neighbors.allocate(self.state.position, extra_capacity=64)
        self.physics = setup.params
        self.probe = probe
        self.n_fluid = scene.n_fluid
        self.n_particles = scene.n_particles

    def readings(self, sigma, n_steps, **kw):
        ph = self.physics._replace(surface_tension=sigma)
        return rollout(self.sim.step_fn, self.sim.probes, self.state, self.nbrs, ph, n_steps, **kw)[1][self.probe]

    def loss_fn(self, data, n_steps, **kw):
        scale = jnp.var(data)
        return lambda sigma: jnp.mean((self.readings(sigma, n_steps, **kw) - data) ** 2) / scale


def cost_table(repeats, quick):
    rows = []
    for label, case, probe, steps in (
            ("drop-coarse-2d (float64)", case_of("drop-coarse-2d"), "column", 40),
            ("parametric-2d l0 = 0.02 (float32)", tank_case(), "side-column", 100 if quick else 200)):
        s = Setup(case, probe)
        dtype = s.model.solver.dtype
        sigma = jnp.asarray(0.0728, dtype)
        data = jit(lambda x: s.readings(x, steps))(sigma)
        forward = jit(s.loss_fn(data, steps))
        t_fwd, c_fwd = timed(lambda: forward(sigma * 1.1), repeats)
        for remat in (None, 10):
            grad = jit(jax.value_and_grad(s.loss_fn(data, steps, checkpoint_every=remat)))
            t_grad, c_grad = timed(lambda: grad(sigma * 1.1), repeats)
            rows.append((label, s.n_particles, steps, remat, t_fwd, c_fwd, t_grad, c_grad))
    lines = ["| scene | particles | steps | checkpoint_every | forward s | forward compile s | gradient s | "
             "gradient compile s | gradient / forward |", "|---|---|---|---|---|---|---|---|---|"]
    for label, n, steps, remat, tf, cf, tg, cg in rows:
        lines.append(f"| {label} | {n} | {steps} | {remat or '-'} | {tf:.3f} | {cf:.1f} | {tg:.3f} | {cg:.1f} | "
                     f"{tg / tf:.2f} |")
    return lines


def memory_table(quick):
    s = Setup(tank_case(), "side-column")
    dtype = s.model.solver.dtype
    sigma = jnp.asarray(0.0728, dtype)
    lines = ["| horizon (steps) | checkpoint_every | gradient temporaries MiB | forward temporaries MiB |",
             "|---|---|---|---|"]
    for steps in ((100, 300) if quick else (200, 800)):
        data = jnp.zeros(steps, dtype)
        fwd = jit(s.loss_fn(data, steps)).lower(sigma).compile().memory_analysis().temp_size_in_bytes
        for remat in (None, int(round(np.sqrt(steps)))):
            grad = jit(jax.grad(s.loss_fn(data, steps, checkpoint_every=remat)))
            mem = grad.lower(sigma).compile().memory_analysis().temp_size_in_bytes
            lines.append(f"| {steps} | {remat or '-'} | {mem / 2**20:.1f} | {fwd / 2**20:.1f} |")
    return lines


def growth_table(quick):
    lines = ["| scene | lambda per step (mean of steps 40-80) | steps for e^10 |", "|---|---|---|"]
    for name, sets in (("still-water-2d", []), ("parametric-2d", ["time.settle=0.0", "motion.heave_amplitude=0.0"]),
                       ("parametric-2d", ["time.settle=0.0"]),
                       ("parametric-2d + sigma 0.0728", ["time.settle=0.0", "fluid.surface_tension=0.0728"]),
                       ("drop-coarse-2d", []), ("drop-coarse-2d", ['solver.operators.gradient="classic"']),
                       ("drop-2d", ["scene.deformation=0.1", "time.dt=5e-4"])):
        base = name.split(" ")[0]
        c = case_of(base, 'solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-12", *sets)
        lam = float(np.mean(calibrate.tangent_growth(c, 80)[40:]))
        label = f"{base} " + " ".join(sets)
        lines.append(f"| {label} | {lam:+.3f} | {10 / lam:.0f} |" if lam > 0 else f"| {label} | {lam:+.3f} | - |")
    return lines


def horizon_study(quick):
    """Loss against sigma at three horizons, gradient size against horizon (tank with sigma)."""
    s = Setup(tank_case('solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-12"), "side-column")
    horizons = (25, 100, 400) if not quick else (25, 100)
    sigmas = np.geomspace(0.02, 0.3, 9 if not quick else 5)
    out = {"loss": {}, "grad": [], "secant": []}
    longest = max(horizons)
    truth = np.asarray(jit(lambda x: s.readings(x, longest))(0.0728))
    for n in horizons:
        f = jit(s.loss_fn(jnp.asarray(truth[:n]), n))
        out["loss"][n] = [float(f(x)) for x in sigmas]
    grad_horizons = (10, 25, 50, 100, 200, 400) if not quick else (10, 25, 50, 100)
    for n in grad_horizons:
        f = s.loss_fn(jnp.asarray(truth[:n]), n)
        g = jit(jax.grad(lambda th: f(jnp.exp(th))))
        out["grad"].append(abs(float(g(jnp.log(0.1)))))
        fj = jit(f)
        out["secant"].append(abs(float((fj(0.1) - fj(0.05)) / np.log(2.0))))
    return horizons, sigmas, grad_horizons, out


def twin_large(quick):
    """drop-2d at R = 10 l0: full gradients over 15 and 25 steps, and 50 steps cut into 10-step
    segments, each from sigma = 0.2 and 0.03 (truth 0.0728)."""
    lines = ["| window (steps) | segment_steps | start sigma | fitted sigma | error | iterations | message | "
             "loss start -> end | wall s |", "|---|---|---|---|---|---|---|---|---|"]
    n_fluid = 0
    for steps, segment in ((15, None), (25, None), (50, 10)):
        case = case_of("drop-2d", "scene.deformation=0.1", 'solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-12",
                       "time.dt=5e-4", f"time.t_end={steps * 5e-4}")
        case = dataclasses.replace(case, probes=(ProbeSpec("column", "wave-column", (0.0,)),))
        setup = case.build()
        scene, model, probes = setup.scene, setup.model, setup.probes
        n_fluid = scene.n_fluid
        sim = Simulation(setup, steps)
        res = sim.run(t_end=case.time.t_end, state=setup.start, throw=True)
        data = calibrate.data_from_arrays(res.time, {"column": res.probes["column"]})
        for start in (0.2, 0.03):
            r = calibrate.fit(case, data, {"fluid.surface_tension": start}, iterations=30 if quick else 80,
                              segment_steps=segment, method="adam", horizon=False, uncertainty=False)
            sigma = r.parameters["fluid.surface_tension"]
            lines.append(f"| {steps} | {segment or '-'} | {start} | {sigma:.5g} | {100 * (sigma / 0.0728 - 1):+.1f}% | "
                         f"{len(r.history['loss'])} | {r.message} | {r.history['loss'][0]:.3g} -> "
                         f"{r.history['loss'][-1]:.3g} | {r.wall_seconds:.0f} |")
    return [f"{n_fluid} fluid particles, float64, dt = 0.5 ms (mode-2 period 0.30 s = 600 steps), truth 0.0728 N/m.",
            ""] + lines


def twin_period(quick, periods=1):
    """drop-coarse-2d over whole mode-2 periods (150 steps each) with the exact, untruncated
    gradient, from sigma = 0.2 and 0.03 (truth 0.0728): the window a fit of sigma wants."""
    steps, iterations = (40, 20) if quick else (150 * periods, 60)
    case = case_of("drop-coarse-2d", f"time.t_end={steps * 2e-3}")
    truth = case.run()
    if not truth.ok:
        return [f"The twin data run failed: {truth.message}"]
    data = calibrate.data_from_arrays(truth.time, {"column": truth.probes["column"]})
    lines = ["| window (steps) | start sigma | fitted sigma | error | iterations | message | loss start -> lowest | "
             "wall s |", "|---|---|---|---|---|---|---|---|"]
    for start in (0.2, 0.03):
        r = calibrate.fit(case, data, {"fluid.surface_tension": start}, iterations=iterations, method="adam",
                          horizon=False, uncertainty=False)
        sigma = r.parameters["fluid.surface_tension"]
        lines.append(f"| {steps} | {start} | {sigma:.5g} | {100 * (sigma / 0.0728 - 1):+.2f}% | "
                     f"{len(r.history['loss'])} | {r.message} | {r.history['loss'][0]:.3g} -> "
                     f"{min(r.history['loss']):.3g} | {r.wall_seconds:.0f} |")
    return [f"drop-coarse-2d (R = 5 l0, float64, cg_tol 1e-12, dt = 2 ms), twin data at 0.0728 N/m over {steps} "
            f"steps; at most {iterations} iterations of Adam (clipped, the default optimiser); the fit returns the "
            "lowest loss seen.",
            "", *lines]


def drop_window_growth(quick):
    """The drops' tangent growth over a whole mode-2 period (0.30 s) at several dt: per step and
    per second of the drop's time (two random tangents each), then the twin fit over two periods."""
    lines = ["| scene | dt [ms] | steps a period | lambda per step (tangents 1, 2) | per second | e-folds a period |",
             "|---|---|---|---|---|---|"]
    runs = [("drop-coarse-2d", 2e-3), ("drop-coarse-2d", 1e-3), ("drop-coarse-2d", 5e-4), ("drop-2d", 2.5e-4)]
    for name, dt in runs[:2] if quick else runs:
        c = case_of(name, 'solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-12", f"time.dt={dt}")
        steps = int(round((40 if quick else 150) * 2e-3 / dt))
        lam = [float(np.mean(calibrate.tangent_growth(c, steps, seed=k))) for k in (0, 1)]
        m = float(np.mean(lam))
        lines.append(f"| {name} | {dt * 1e3:g} | {steps} | {lam[0]:+.4f}, {lam[1]:+.4f} | {m / dt:+.1f} | "
                     f"{m * steps:.1f} |")
    return [*lines, "", "The twin fit over two mode-2 periods (the case's dt), Adam:", "",
            *twin_period(quick, periods=2), "", "Gauss-Newton (the default) from 0.2 N/m, on the whole window and "
            "with continuation (the first period's fit first):", "", *continuation_rows(quick)]


def continuation_rows(quick):
    steps = 40 if quick else 300
    case = case_of("drop-coarse-2d", f"time.t_end={steps * 2e-3}")
    truth = case.run()
    data = calibrate.data_from_arrays(truth.time, {"column": truth.probes["column"]})
    lines = ["| window (steps) | continuation | fitted sigma | error | iterations | message | wall s |",
             "|---|---|---|---|---|---|---|"]
    for stages in (None, (0.5,)):
        r = calibrate.fit(case, data, {"fluid.surface_tension": 0.2}, continuation=stages, uncertainty=False)
        sigma = r.parameters["fluid.surface_tension"]
        lines.append(f"| {steps} | {stages or '-'} | {sigma:.6g} | {100 * (sigma / 0.0728 - 1):+.3f}% | "
                     f"{len(r.history['loss'])} | {r.message} | {r.wall_seconds:.0f} |")
    return lines


def horizon_lines(quick):
    horizons, sigmas, grad_h, study = horizon_study(quick)
    lines = ["| horizon (steps) | " + " | ".join(f"loss at sigma = {x:.3g}" for x in sigmas) + " |",
             "|---|" + "---|" * len(sigmas)]
    for n in horizons:
        lines.append(f"| {n} | " + " | ".join(f"{v:.2e}" for v in study["loss"][n]) + " |")
    lines += ["", "| horizon (steps) | abs d loss / d log sigma at 0.1 (exact gradient) | abs secant 0.05..0.1 |",
              "|---|---|---|"]
    for n, g, sct in zip(grad_h, study["grad"], study["secant"]):
        lines.append(f"| {n} | {g:.3e} | {sct:.3e} |")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for n in horizons:
        a.loglog(sigmas, study["loss"][n], "o-", label=f"{n} steps ({n * 2e-3:.2f} s)")
    a.axvline(0.0728, color="k", lw=0.8)
    a.set_xlabel("sigma [N/m]")
    a.set_ylabel("loss (twin data at 0.0728)")
    a.legend(fontsize=8)
    a.set_title("tank (parametric-2d): loss against sigma", fontsize=9)
    b.semilogy(grad_h, study["grad"], "o-", label="|exact gradient| at sigma = 0.1")
    b.semilogy(grad_h, study["secant"], "s--", label="|secant slope| 0.05..0.1")
    b.set_xlabel("horizon [steps]")
    b.set_ylabel("|d loss / d log sigma|")
    b.legend(fontsize=8)
    b.set_title("gradient size against horizon", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "gradient_horizon.png", dpi=110)
    plt.close(fig)
    return lines


SECTIONS = {
    "cost": ("Cost of one gradient against one forward run", "", None),
    "memory": ("Memory of the gradient, with and without rematerialisation",
               "Temporary buffers of the compiled `jax.grad` (XLA memory analysis): what reverse mode stores for "
               "the backward pass. `checkpoint_every = sqrt(horizon)` stores one state per block and recomputes "
               "the block.", None),
    "growth": ("Tangent growth (calibrate.tangent_growth, float64)",
               "lambda: mean log growth per step of a random position tangent along the trajectory. The exact "
               "gradient of a window of k steps carries particle-scale sensitivity amplified by about "
               "e^(lambda k).", None),
    "horizon": ("Tank with surface tension (parametric-2d, sigma = 0.0728 N/m twin data, float64)",
                "Loss against sigma at three horizons, and the exact gradient's size against the horizon beside "
                "the coarse secant slope (gradient_horizon.png).", None),
    "twin": ("Twin experiment, larger: drop-2d at R = 10 l0", "", None),
    "period": ("Twin experiment over a whole mode-2 period: drop-coarse-2d, 150 steps, exact gradient", "", None),
    "drop-window": ("The drops' tangent growth over a whole mode-2 period against dt, and a fit over two periods",
                    "lambda over all the period's steps (the tangent starts random, so its first steps decay), "
                    "per step and per second of the drop's time.", None),
}
OUT = RESULTS  # where this run writes: results/, or results/<tag>/ for a variant (--tag)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="shorter horizons and fewer points (a smoke run)")
    ap.add_argument("--sections", default=",".join(SECTIONS), help=f"which to (re)measure, of {','.join(SECTIONS)}; "
                    "the others keep their last results")
    variants.add_arguments(ap)
    args = ap.parse_args()
    global OUT
    SETS.extend(args.sets)
    OUT = variants.results_dir(RESULTS, args.tag)
    device = f"{jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), jax {jax.__version__}"
    parts = OUT / "gradient_cost"
    parts.mkdir(parents=True, exist_ok=True)
    run = {"cost": lambda: cost_table(args.repeats, args.quick), "memory": lambda: memory_table(args.quick),
           "growth": lambda: growth_table(args.quick), "horizon": lambda: horizon_lines(args.quick),
           "twin": lambda: twin_large(args.quick), "period": lambda: twin_period(args.quick),
           "drop-window": lambda: drop_window_growth(args.quick)}
    for name in args.sections.split(","):
        if name not in SECTIONS:
            raise SystemExit(f"--sections: {name!r} is not one of {', '.join(SECTIONS)}")
        t0 = time.perf_counter()
        lines = run[name]()
        title, intro, _ = SECTIONS[name]
        stamp = (f"Measured by `benchmarks/gradient_cost.py --sections {name}{' --quick' if args.quick else ''}"
                 f"{variants.flags(args)}` "
                 f"on {device} in {time.perf_counter() - t0:.0f} s; timings are medians of {args.repeats} calls "
                 "after a warm-up, compile times apart.")
        (parts / f"{name}.md").write_text("\n".join([f"## {title}", "", stamp, "", *([intro, ""] if intro else []),
                                                    *lines]) + "\n")
    md = ["# Gradients through a run: cost, memory, horizon" + (f" ({', '.join(args.sets)})" if args.sets else ""), ""]
    for name in SECTIONS:
        if (parts / f"{name}.md").is_file():
            md += [(parts / f"{name}.md").read_text()]
    (OUT / "gradient_cost.md").write_text("\n".join(md))
    print("\n".join(md))


if __name__ == "__main__":
    main()
