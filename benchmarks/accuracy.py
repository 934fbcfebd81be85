"""Accuracy against cost (issue 8, first part): each validation scene's error against its
independent reference, with the wall time, over resolution and solver variants.

    .venv/bin/python benchmarks/accuracy.py [--quick]

Scenes and references (2D, float32 unless the variant says otherwise):
- still water (still-water-2d, settled 1 s, then 2 s): the time-averaged pressure of the bottom
  wall particles at the centre against hydrostatics rho g (h - z_wall), z_wall = -l0/2; and the
  spurious flow: the largest particle speed of each step, averaged over the last second, over
  sqrt(g h).
- free decay (free-decay-2d: a 5 mm mode-1 wave, settled as the case says): the zero-crossing
  period of the side column probe over 2 linear periods against linear theory 2 pi / omega_1,
  omega_1^2 = g k tanh(k h), k = pi / B.
- drop (drop-square-2d: a square of half-width 1 cm relaxing to a circle, 1.5 s): the centre
  pressure averaged over t > 0.9 s against Laplace, sigma / R with R from the fluid area.
Variants: l0 at three values (dt scaled with l0, the same Courant number), and at the base l0:
dt / 2, cg_tol 1e-6 and 1e-7 (float32 cannot reach 1e-7 here: that run fails, and says so),
float64 (cg_tol 1e-10), the classic gradient, the classic kernel.
Per run: error, ms per step (median chunk after the first, so without compile), steps, total
seconds (with compile and settling), particles. Writes benchmarks/results/accuracy.md (the table and
the observed order of convergence in l0) and accuracy.png (error against total seconds).
"""
from __future__ import annotations

import argparse
import math
import platform
import statistics
import time
from pathlib import Path

import jax
import numpy as np

from jaxmps import analysis, casefile, cases, theory
from jaxmps.simulate import RunFailed, Simulation

RESULTS = Path(__file__).parent / "results"
G = 9.81


def timed_run(case, t_end):
    scene, model, probes, excitation = case.build()
    sim = Simulation(model, case.time.chunk_steps, probes)
    t0 = time.perf_counter()
    state = case.initial_state(sim, scene)
    marks = []
    result = sim.run(t_end=t_end, state=state, excitation=excitation,
                     on_chunk=lambda c: marks.append(time.perf_counter()))
    total = time.perf_counter() - t0
    chunk_times = np.diff(marks)
    ms = 1000 * statistics.median(chunk_times) / case.time.chunk_steps if len(chunk_times) else float("nan")
    return scene, result, ms, total


def still_water(case):
    scene, r, ms, total = timed_run(case, 2.0)
    h, l0 = case.scene.depth, case.scene.l0
    late = r.time > 1.0
    p = np.mean(r.probes["bottom-centre"][late])
    exact = case.fluid.density * G * (h + l0 / 2)
    speed = np.mean(r.diagnostics["max_speed"][late]) / math.sqrt(G * h)
    return scene, r, ms, total, {"bottom pressure error": p / exact - 1, "spurious max speed / sqrt(gh)": speed}


def free_decay(case):
    B, h = case.scene.tank[0], case.scene.depth
    w1 = theory.omega_n(1, B, h)
    scene, r, ms, total = timed_run(case, 2 * 2 * math.pi / w1)
    period = analysis.zero_crossing_period(r.time, r.probes["side-column"])
    return scene, r, ms, total, {"period error": period / (2 * math.pi / w1) - 1}


def drop(case):
    scene, r, ms, total = timed_run(case, 1.5)
    radius = math.sqrt(scene.n_fluid * scene.l0**2 / math.pi)
    late = r.time > 0.9
    p = np.mean(r.probes["centre-pressure"][late])
    return scene, r, ms, total, {"Laplace pressure error": p / (case.fluid.surface_tension / radius) - 1}


def variants(base, l0s, base_l0):
    out = []
    for l0 in l0s:
        out.append((f"l0 = {l0}", base.at_resolution(l0)))
    b = base.at_resolution(base_l0)
    out += [(f"l0 = {base_l0}, dt / 2", b.override({"time.dt": b.time.dt / 2})),
            (f"l0 = {base_l0}, cg_tol 1e-6", b.override({"solver.cg_tol": 1e-6})),
            (f"l0 = {base_l0}, cg_tol 1e-7", b.override({"solver.cg_tol": 1e-7})),
            (f"l0 = {base_l0}, float64", casefile.apply_sets(b, ['solver.precision="float64"', "solver.cg_tol=1e-10"])),
            (f"l0 = {base_l0}, classic gradient", casefile.apply_sets(b, ['solver.gradient="classic"'])),
            (f"l0 = {base_l0}, classic kernel", casefile.apply_sets(b, ['solver.kernel="classic"']))]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="two coarse resolutions, no variants (a smoke run)")
    args = ap.parse_args()
    still = casefile.apply_sets(cases.get("still-water-2d"), ["time.settle=1.0"])
    scenes = [("still water", still_water, still, (0.04, 0.02, 0.01), 0.02,
               "hydrostatics rho g (h - z_wall); sqrt(g h)"),
              ("free decay", free_decay, cases.get("free-decay-2d"), (0.04, 0.02, 0.01), 0.02,
               "linear theory 2 pi / omega_1, omega_1^2 = g k tanh(k h)"),
              ("drop", drop, cases.get("drop-square-2d"), (0.002, 0.0014, 0.001), 0.001,
               "Laplace sigma / R (R from the fluid area)")]
    rows = []
    t_start = time.perf_counter()
    for name, fn, base, l0s, base_l0, reference in scenes:
        cfgs = [(f"l0 = {l0}", base.at_resolution(l0)) for l0 in l0s[:2]] if args.quick else variants(base, l0s,
                                                                                                      base_l0)
        for label, case in cfgs:
            try:
                scene, r, ms, total, errors = fn(case)
            except RunFailed as e:  # a variant that cannot run is a result too (float32 at cg_tol 1e-7)
                rows.append({"scene": name, "variant": label, "metric": "-", "reference": reference,
                             "error": float("nan"), "ms": float("nan"), "steps": int(e.result.state.step),
                             "total": float("nan"), "particles": case.build_scene().n_particles, "l0": case.scene.l0,
                             "status": "failed in settling: " + e.result.message.split(";")[0]})
                print(name, label, "failed:", e.result.message, flush=True)
                continue
            for metric, err in errors.items():
                rows.append({"scene": name, "variant": label, "metric": metric, "reference": reference,
                             "error": float(err), "ms": ms, "steps": int(r.state.step), "total": total,
                             "particles": scene.n_particles, "l0": case.scene.l0, "status": r.message})
            print(name, label, errors, f"{ms:.2f} ms/step, {total:.0f} s", flush=True)
    device = f"{jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), jax {jax.__version__}"
    md = ["# Accuracy against cost", "",
          f"Made by `benchmarks/accuracy.py{' --quick' if args.quick else ''}` on {device} in "
          f"{time.perf_counter() - t_start:.0f} s (2D, float32 unless stated; dt scaled with l0).", "",
          "| scene | variant | metric | reference | error | ms per step | steps | total s | particles | run |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ok = "completed" if r["status"].startswith("completed") else r["status"]
        md.append(f"| {r['scene']} | {r['variant']} | {r['metric']} | {r['reference']} | {r['error']:+.4f} | "
                  f"{r['ms']:.2f} | {r['steps']} | {r['total']:.0f} | {r['particles']} | {ok} |")
    md += ["", "## Observed order of convergence in l0", "",
           "Slope of log |error| against log l0 over the resolution variants (positive: the error falls as l0 "
           "falls); a scene whose error does not fall has no order, and says so.", "",
           "| scene | metric | errors at the l0 values | order |", "|---|---|---|---|"]
    for name, _, _, l0s, _, _ in scenes:
        for metric in sorted({r["metric"] for r in rows if r["scene"] == name}):
            pts = [(r["l0"], abs(r["error"])) for r in rows if r["scene"] == name and r["metric"] == metric
                   and r["variant"].startswith("l0 = ") and "," not in r["variant"]]
            if len(pts) >= 2:
                x, y = np.log([p[0] for p in pts]), np.log([max(p[1], 1e-12) for p in pts])
                order = float(np.polyfit(x, y, 1)[0])
                md.append(f"| {name} | {metric} | " + ", ".join(f"{e:.4f} at {l}" for l, e in pts) +
                          f" | {order:.2f} |")
    (RESULTS / "accuracy.md").write_text("\n".join(md) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    metrics = sorted({(r["scene"], r["metric"]) for r in rows if r["metric"] != "-"})
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.6), squeeze=False)
    for ax, (scene, metric) in zip(axes[0], metrics):
        for r in rows:
            if r["scene"] == scene and r["metric"] == metric and np.isfinite(r["error"]):
                marker = "o" if "," not in r["variant"] else "s"
                ax.loglog(r["total"], max(abs(r["error"]), 1e-6), marker, label=r["variant"])
        ax.set_xlabel("total seconds (2-core CPU)")
        ax.set_ylabel(f"|{metric}|")
        ax.set_title(scene, fontsize=9)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(RESULTS / "accuracy.png", dpi=110)
    print("\n".join(md))


if __name__ == "__main__":
    main()
