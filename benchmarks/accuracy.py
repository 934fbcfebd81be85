"""Accuracy against cost : each validation scene's error against its
independent reference, with the wall time, over resolution and solver variants.

    .venv/bin/python benchmarks/accuracy.py [--quick]

Scenes and references (2D, float32 unless the variant says otherwise):
- still water (still-water-2d, settled 1 s, then 2 s): the time-averaged pressure of the bottom
  wall particles at the centre against hydrostatics rho g (h - z_wall), z_wall = -l0/2; and the
  spurious flow: the largest particle speed of each step, averaged over the last second, over
  sqrt(g h).
- free decay (free-decay-2d: a 5 mm mode-1 wave, settled as the case says): the zero-crossing
  period of the side column probe over 3 linear periods against linear theory 2 pi / omega_1,
  omega_1^2 = g k tanh(k h), k = pi / B.
- drop (drop-square-2d: a square of half-width 1 cm relaxing to a circle, 1.5 s): the centre
  pressure averaged over t > 0.9 s against Laplace, sigma / R with R from the fluid area.
- drop oscillation (drop-2d: R = 1 cm, 5% mode-2 deformation, 0.7 s, about 2.3 periods): the
  zero-crossing period of the aspect moment <x^2> - <z^2> against the inviscid 2D mode-2
  frequency omega^2 = (n^3 - n) sigma / (rho R^3), n = 2 (Rayleigh / Lamb).
- parametric resonance (parametric-2d: a 3 mm mode-1 surface, heave at 2 omega_1, kappa_v = 0.4,
  10 s): the envelope growth rate of the side column probe against the first Mathieu tongue,
  kappa_v omega_1 / 4 minus the damping that free-decay-2d shows at the same l0 over 6 s.
- dam break (dam-break-2d: a = 0.25 m wide, 2a high, to T = t sqrt(2g/a) = 3.2): the surge front
  Z = x / a against the experiment of Martin & Moyce (1952), Fig. 3, n^2 = 2, a = 2.25 in
  (benchmarks/data/martin_moyce_1952.csv, with its provenance): the rms of Z_model / Z_exp - 1
  over the experimental points with Z_exp < 3.8 (the box is 4a wide). The same measure between
  the experiment's two column sizes (a = 1.125 in against 2.25 in) is printed beside it: no
  model can be judged closer than that.
Variants: l0 at three values (dt scaled with l0, the same Courant number) with the default (stable)
scheme, the paper's scheme (`solver.method.scheme = "paper"`: square lattice, eq. 13's flag closure) at
the same three, and at the base l0:
dt / 2, cg_tol 1e-6 and 1e-7 (float32 cannot reach 1e-7 here: that run fails, and says so),
float64 (cg_tol 1e-10), the uncorrected operators of the paper (eqs. 5-6 without the corrective
matrix, `solver.operators.gradient = "symmetric"`), the classic gradient, the classic kernel, and the
preconditioner that "auto" did not choose (the same answer to the solver tolerance, at another
cost). Scenes with walls (all but the drops) run the three l0 values on walls as planes too
(`scene.walls = "planes"`, beside the default's wall particles), once with the stable scheme's
surface excess and once with it at the atmosphere (`solver.method.surface_virtual_excess`). The long scenes (oscillating drop, parametric, dam break) run the l0 values (both
schemes), the uncorrected operators, the classic gradient and the other preconditioner only.
Per run: error, ms per step (median chunk after the first, so without compile), steps, total
seconds (with compile and settling), particles. Writes benchmarks/results/accuracy.md (the table and
the observed order of convergence in l0) and accuracy.png (error against total seconds).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import statistics
import time
from pathlib import Path

import jax
import numpy as np

from jaxmps import analysis, casefile, cases, theory
from jaxmps.coarse_grid import coarse_grid_for  # noqa: E402
from jaxmps import pressure as ppe
from jaxmps import probes as pb
from jaxmps.results import RunFailed
from jaxmps.simulation import Simulation

RESULTS = Path(__file__).parent / "results"
DATA = Path(__file__).parent / "data"
G = 9.81


def timed_run(case, t_end, extra_probes=()):
    setup = case.build()
    scene, model, probes = setup.scene, setup.model, setup.probes
    sim = Simulation(setup, case.time.chunk_steps, [*probes, *(p(scene) for p in extra_probes)])
    t0 = time.perf_counter()
    state = setup.start
    marks = []
    result = sim.run(t_end=t_end, state=state,
                     on_chunk=lambda c: marks.append(time.perf_counter()))
    total = time.perf_counter() - t0
    chunk_times = np.diff(marks)
    ms = 1000 * statistics.median(chunk_times) / case.time.chunk_steps if len(chunk_times) else float("nan")
    return scene, result, ms, total


def still_water(case):
    scene, r, ms, total = timed_run(case, 2.0)
    h, l0 = scene.still_level, case.scene.l0  # the fluid's volume over the floor: the depth when square
    late = r.time > 1.0
    p = np.mean(r.probes["bottom-centre"][late])
    exact = case.fluid.density * G * (h + l0 / 2)
    speed = np.mean(r.diagnostics["max_speed"][late]) / math.sqrt(G * h)
    return scene, r, ms, total, {"bottom pressure error": p / exact - 1, "spurious max speed / sqrt(gh)": speed}


def free_decay(case):
    B, h = case.scene.tank[0], case.scene.depth
    w1 = theory.omega_n(1, B, h)
    # three periods, read by the least-squares sinusoid through the whole record: zero crossings of
    # the side probe over a jittering surface scattered by several per cent between variants that
    # should agree (+1.7% to +11.7% over two periods at l0 = 0.02 m, tests/test_waves.py)
    scene, r, ms, total = timed_run(case, 3 * 2 * math.pi / w1)
    period = 2 * math.pi / analysis.fitted_frequency(r.time, r.probes["side-column"], w1)
    return scene, r, ms, total, {"period error": period / (2 * math.pi / w1) - 1}


def drop(case):
    scene, r, ms, total = timed_run(case, 1.5)
    radius = math.sqrt(scene.n_fluid * scene.l0**2 / math.pi)
    late = r.time > 0.9
    p = np.mean(r.probes["centre-pressure"][late])
    return scene, r, ms, total, {"Laplace pressure error": p / (case.fluid.surface_tension / radius) - 1}


def drop_oscillation(case):
    nf = case.build_scene().n_fluid

    def moment(scene):
        def reading(st):
            x = st.position[:nf] - st.position[:nf].mean(axis=0)
            return (x[:, 0] ** 2).mean() - (x[:, -1] ** 2).mean()
        return pb.Probe("moment", reading, "m^2")

    scene, r, ms, total = timed_run(case, 0.7, [moment])
    radius = math.sqrt(scene.n_fluid * scene.l0**2 / math.pi)
    omega = math.sqrt(6 * case.fluid.surface_tension / (case.fluid.density * radius**3))
    period = analysis.zero_crossing_period(r.time, r.probes["moment"])
    return scene, r, ms, total, {"mode-2 period error": period / (2 * math.pi / omega) - 1}


def parametric(case):
    l0 = case.scene.l0
    w1 = theory.omega_n(1, case.scene.tank[0], case.scene.depth)
    # the companion free decay runs with the variant's solver and walls, so the damping is its own
    decay = cases.get("free-decay-2d").at_resolution(l0)
    decay = dataclasses.replace(decay, solver=case.solver,
                                scene=dataclasses.replace(decay.scene, walls=case.scene.walls,
                                                          wall_velocity=case.scene.wall_velocity))
    _, rd, _, total_d = timed_run(decay, 6.0)
    damping = -analysis.envelope_growth_rate(rd.time, rd.probes["side-column"], (0.0, 6.0))
    scene, r, ms, total = timed_run(case, 10.0)
    growth = analysis.envelope_growth_rate(r.time, r.probes["side-column"], (0.0, 10.0))
    kappa = case.motion.heave_amplitude * case.motion.heave_omega**2 / G
    expect = theory.growth_rate(case.motion.heave_omega, w1, kappa, damping)
    print(f"  parametric l0={l0}: growth {growth:+.3f} 1/s, damping {damping:.3f} 1/s, theory {expect:+.3f} 1/s")
    return scene, r, ms, total + total_d, {"growth rate error": growth / expect - 1}


def _martin_moyce():
    lines = [ln for ln in (DATA / "martin_moyce_1952.csv").read_text().splitlines() if not ln.startswith("#")]
    assert lines[0] == "a_inch,T,Z", lines[0]
    d = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    return {a: (d[d[:, 0] == a, 1], d[d[:, 0] == a, 2]) for a in (1.125, 2.25)}


def front_error(T, Z, T_exp, Z_exp, z_max=3.8):
    """rms of Z(T_exp) / Z_exp - 1 over the experimental points with Z_exp < z_max inside T's span."""
    keep = (Z_exp < z_max) & (T_exp <= T[-1]) & (T_exp >= T[0])
    return float(np.sqrt(np.mean((np.interp(T_exp[keep], T, Z) / Z_exp[keep] - 1) ** 2)))


def dam_break(case):
    a = case.scene.blocks[0][1][0]
    nf = case.build_scene().n_fluid
    front = lambda scene: pb.Probe("front", lambda st: st.position[:nf, 0].max() + 0.5 * scene.l0, "m")
    t_end = 3.2 / math.sqrt(2 * G / a)
    scene, r, ms, total = timed_run(case, t_end, [front])
    exp = _martin_moyce()
    T, Z = r.time * math.sqrt(2 * G / a), r.probes["front"] / a
    spread = front_error(*exp[1.125], *exp[2.25])
    err = front_error(T, Z, *exp[2.25])
    print(f"  dam break l0={case.scene.l0}: rms front error {err:.3f} (the experiment's two sizes differ by {spread:.3f})")
    return scene, r, ms, total, {"surge front rms error": err}


def _other_preconditioner(case, l0):
    """The case with the preconditioner "auto" did not pick for it (same answer to the tolerance)."""
    other = "jacobi" if coarse_grid_for(case.build_scene(), case.solver) else "two-level"
    return f"l0 = {l0}, {other} preconditioner", casefile.apply_sets(case, [f'solver.pressure.preconditioner="{other}"'])


def variants(base, l0s, base_l0, full=True):
    out = []
    for l0 in l0s:
        out.append((f"l0 = {l0}", base.at_resolution(l0)))
    # the paper's scheme beside the default at every resolution: what the stable one changes in each scene
    for l0 in l0s:
        out.append((f"l0 = {l0}, paper's scheme", casefile.apply_sets(base.at_resolution(l0), ['solver.method.scheme="paper"'])))
    # walls as planes beside the wall particles at every resolution (scenes with walls), with the
    # surface rows' excess virtual particles at the last pressure (the stable scheme's) and at the
    # atmosphere (what waves on planes need: docs/method-choices.md, "Walls as planes")
    planes = [("walls as planes", ['scene.walls="planes"']),
              ("walls as planes, excess at the atmosphere",
               ['scene.walls="planes"', 'solver.method.surface_virtual_excess="atmosphere"'])]
    for label, sets in planes if base.scene.type != "drop" else ():
        out += [(f"l0 = {l0}, {label}", casefile.apply_sets(base.at_resolution(l0), sets)) for l0 in l0s]
    b = base.at_resolution(base_l0)
    tail = [(f"l0 = {base_l0}, uncorrected (the paper's eqs. 5-6)", casefile.apply_sets(b, ['solver.operators.gradient="symmetric"'])),
            (f"l0 = {base_l0}, classic gradient", casefile.apply_sets(b, ['solver.operators.gradient="classic"'])),
            _other_preconditioner(b, base_l0)]
    if not full:
        return out + tail
    out += [(f"l0 = {base_l0}, dt / 2", b.override({"time.dt": b.time.dt / 2})),
            (f"l0 = {base_l0}, cg_tol 1e-6", b.override({"solver.pressure.cg_tol": 1e-6})),
            (f"l0 = {base_l0}, cg_tol 1e-7", b.override({"solver.pressure.cg_tol": 1e-7})),
            (f"l0 = {base_l0}, float64", casefile.apply_sets(b, ['solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-10"])),
            (f"l0 = {base_l0}, classic kernel", casefile.apply_sets(b, ['solver.operators.kernel="classic"']))]
    return out + tail


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="two coarse resolutions, no variants (a smoke run)")
    ap.add_argument("--scenes", nargs="*", default=None, metavar="SCENE",
                    help="run only these scenes (names as in the table, e.g. 'dam break'); the others keep their "
                         "stored rows in results/accuracy/ and the table is assembled from all of them")
    args = ap.parse_args()
    still = casefile.apply_sets(cases.get("still-water-2d"), ["time.settle=1.0"])
    scenes = [("still water", still_water, still, (0.04, 0.02, 0.01), 0.02,
               "hydrostatics rho g (h - z_wall); sqrt(g h)"),
              ("free decay", free_decay, cases.get("free-decay-2d"), (0.04, 0.02, 0.01), 0.02,
               "linear theory 2 pi / omega_1, omega_1^2 = g k tanh(k h); side probe, fitted sinusoid"),
              ("drop", drop, cases.get("drop-square-2d"), (0.002, 0.0014, 0.001), 0.001,
               "Laplace sigma / R (R from the fluid area)"),
              ("drop oscillation", drop_oscillation, cases.get("drop-2d"), (0.002, 0.001, 0.0005), 0.001,
               "inviscid mode 2, omega^2 = 6 sigma / (rho R^3)"),
              ("parametric resonance", parametric, cases.get("parametric-2d"), (0.04, 0.02, 0.01), 0.02,
               "Mathieu tongue kappa_v omega_1 / 4 minus the free-decay damping at that l0"),
              ("dam break", dam_break, cases.get("dam-break-2d"), (0.02, 0.01, 0.005), 0.01,
               "Martin & Moyce (1952) Fig. 3, n^2 = 2, a = 2.25 in (benchmarks/data)")]
    long_scenes = {"drop oscillation", "parametric resonance", "dam break"}
    known = [sc[0] for sc in scenes]
    for name in args.scenes or ():
        if name not in known:
            raise SystemExit(f"--scenes: {name!r} is not one of {known}")
    # each scene's rows are kept in results/accuracy/<scene>.json as soon as it is done, so a crash
    # or an interrupt loses at most the scene that was running, and one scene can be rerun alone
    fragments = RESULTS / "accuracy"
    fragments.mkdir(exist_ok=True)
    device = f"{jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), jax {jax.__version__}"
    for name, fn, base, l0s, base_l0, reference in scenes:
        if args.scenes is not None and name not in args.scenes:
            continue
        rows = []
        t_scene = time.perf_counter()
        cfgs = ([(f"l0 = {l0}", base.at_resolution(l0)) for l0 in l0s[:2]] if args.quick
                else variants(base, l0s, base_l0, full=name not in long_scenes))
        for label, case in cfgs:
            def no_result(steps, status):
                return {"scene": name, "variant": label, "metric": "-", "reference": reference,
                        "error": float("nan"), "ms": float("nan"), "steps": steps, "total": float("nan"),
                        "particles": case.build_scene().n_particles, "l0": case.scene.l0, "status": status}
            try:
                scene, r, ms, total, errors = fn(case)
            except RunFailed as e:  # a variant that cannot run is a result too (float32 at cg_tol 1e-7)
                rows.append(no_result(int(e.result.state.step), "failed in settling: " + e.result.message.split(";")[0]))
                print(name, label, "failed:", e.result.message, flush=True)
                continue
            except ValueError as e:  # the run completed but its reading has no answer (no zero crossings)
                rows.append(no_result(0, f"no reading: {e}"))
                print(name, label, "no reading:", e, flush=True)
                continue
            for metric, err in errors.items():
                rows.append({"scene": name, "variant": label, "metric": metric, "reference": reference,
                             "error": float(err), "ms": ms, "steps": int(r.state.step), "total": total,
                             "particles": scene.n_particles, "l0": case.scene.l0, "status": r.message})
            print(name, label, errors, f"{ms:.2f} ms/step, {total:.0f} s", flush=True)
        made = {"command": f"benchmarks/accuracy.py{' --quick' if args.quick else ''}", "device": device,
                "date": time.strftime("%Y-%m-%d"), "seconds": time.perf_counter() - t_scene}
        (fragments / f"{name.replace(' ', '_')}.json").write_text(json.dumps({"made": made, "rows": rows}, indent=1))
    rows, provenance = [], []
    for name in known:
        path = fragments / f"{name.replace(' ', '_')}.json"
        if path.is_file():
            stored = json.loads(path.read_text())
            rows += stored["rows"]
            m = stored["made"]
            provenance.append(f"{name}: `{m['command']}` on {m['device']}, {m['date']}, {m['seconds']:.0f} s")
    md = ["# Accuracy against cost", "",
          "Made by `.venv/bin/python benchmarks/accuracy.py` (2D, float32 unless stated; dt scaled with l0); each "
          "scene's rows come from results/accuracy/<scene>.json:", "", *[f"- {p}" for p in provenance], "",
          "| scene | variant | metric | reference | error | ms per step | steps | total s | particles | run |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ok = "completed" if r["status"].startswith("completed") else r["status"]
        md.append(f"| {r['scene']} | {r['variant']} | {r['metric']} | {r['reference']} | {r['error']:+.4f} | "
                  f"{r['ms']:.2f} | {r['steps']} | {r['total']:.0f} | {r['particles']} | {ok} |")
    exp = _martin_moyce()
    md += ["", f"Dam-break reference floor: the experiment's two column sizes (a = 1.125 in against 2.25 in) differ "
           f"by an rms {front_error(*exp[1.125], *exp[2.25]):.3f} in Z over the same points.", ""]
    md += ["## Observed order of convergence in l0", "",
           "Slope of log |error| against log l0 over the resolution variants (positive: the error falls as l0 "
           "falls); a scene whose error does not fall has no order, and says so.", "",
           "| scene | metric | scheme | errors at the l0 values | order |", "|---|---|---|---|---|"]
    resolution_only = {"default (stable)": lambda v: "," not in v, "paper": lambda v: v.endswith(", paper's scheme"),
                       "walls as planes": lambda v: v.endswith(", walls as planes"),
                       "planes, excess at the atmosphere": lambda v: v.endswith(", excess at the atmosphere")}
    for name, _, _, l0s, _, _ in scenes:
        for metric in sorted({r["metric"] for r in rows if r["scene"] == name}):
            for scheme, picks in resolution_only.items():
                pts = [(r["l0"], abs(r["error"])) for r in rows if r["scene"] == name and r["metric"] == metric
                       and r["variant"].startswith("l0 = ") and picks(r["variant"])]
                if len(pts) >= 2:
                    x, y = np.log([p[0] for p in pts]), np.log([max(p[1], 1e-12) for p in pts])
                    order = float(np.polyfit(x, y, 1)[0])
                    md.append(f"| {name} | {metric} | {scheme} | " + ", ".join(f"{e:.4f} at {l}" for l, e in pts) +
                              f" | {order:.2f} |")
    (RESULTS / "accuracy.md").write_text("\n".join(md) + "\n")

    import matplotlib
    import matplotlib.ticker
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    metrics = sorted({(r["scene"], r["metric"]) for r in rows if r["metric"] != "-"})
    ncol = min(4, len(metrics))
    nrow = -(-len(metrics) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.6 * nrow), squeeze=False)
    for ax in axes.flat[len(metrics):]:
        ax.set_visible(False)
    for ax, (scene, metric) in zip(axes.flat, metrics):
        for r in rows:
            if r["scene"] == scene and r["metric"] == metric and np.isfinite(r["error"]):
                # circles: the default at each l0; triangles: the paper's scheme; squares: other variants
                marker = "o" if "," not in r["variant"] else "^" if r["variant"].endswith("paper's scheme") else "s"
                ax.loglog(r["total"], max(abs(r["error"]), 1e-6), marker, label=r["variant"])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # the decades alone: readable
        ax.set_xlabel("total seconds (2-core CPU)")
        ax.set_ylabel(f"|{metric}|")
        ax.set_title(f"{scene}: {metric}", fontsize=9)
        ax.legend(fontsize=5, framealpha=0.6)
    fig.tight_layout()
    fig.savefig(RESULTS / "accuracy.png", dpi=110)
    print("\n".join(md))


if __name__ == "__main__":
    main()
