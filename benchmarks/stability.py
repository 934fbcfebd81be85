"""Stability at the extremes , the long part: the stable envelope in (dt, l0, kappa_v)
and 60 s runs with their conservation figures.

    .venv/bin/python benchmarks/stability.py [--t-map 5] [--t-long 60] [--skip-long]
    .venv/bin/python benchmarks/stability.py --set 'solver.method.scheme="stable"' --tag stable

1. Envelope: the 2D tank (parametric-2d: 1 m x 0.2 m water, heave at 2 omega_1 on an initial
   3 mm mode-1 surface, settled 1 s) at l0 = 0.05 and 0.025 m, dt = 0.5, 1 and 2 times the
   Courant-scaled step (2e-3 s x l0 / 0.02 m), kappa_v = 0.3, 0.534, 0.8, 1.0, 1.2, each
   kappa row one vmapped batch, for `t-map` seconds. Each member either completes or stops
   with its cause; the table gives the outcome, the time reached and the particles escaped.
2. Long runs, `t-long` seconds at l0 = 0.02 m: still water and the parametric case at
   kappa_v = 0.4: fluid particle count (escaped), mean water level drift, a volume figure from
   the number density, V / V0 = mean over fluid particles of min(n0 / n_i, 1) (1: no
   compression; surface particles count as 1), and for still water the mechanical energy
   per unit mass, 0.5 |u|^2 + g z, against its start.
Writes benchmarks/results/stability.md and stability_map.png (`--tag T`: the same in results/T/);
docs/stability.md quotes them. `--set` adds case assignments to every run (another scheme).
"""
from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import variants  # benchmarks/variants.py: these scripts run from this folder

from jaxmps import casefile, cases, sweep
from jaxmps import operators as ops
from jaxmps.compile import jit
from jaxmps.checks import CAUSES
from jaxmps.simulation import Simulation

RESULTS = Path(__file__).parent / "results"
KAPPAS = (0.3, 0.534, 0.8, 1.0, 1.2)
SHORT = {0: "completed", 1: "non-finite", 2: "CG failed", 3: "Courant", 4: "escaped"}


def envelope(t_map, sets=()):
    rows = []
    for l0 in (0.05, 0.025):
        for factor in (0.5, 1.0, 2.0):
            dt = 2e-3 * l0 / 0.02 * factor
            try:
                c = casefile.apply_sets(cases.get("parametric-2d"), [f"scene.l0={l0}", f"time.dt={dt}",
                                                                     "time.settle=1.0", *sets])
            except ValueError as e:  # the pre-run Courant estimate refuses it: that is an outcome too
                rows += [(l0, dt, k, "refused", 0.0, 0, str(e).split(";")[0]) for k in KAPPAS]
                continue
            w = c.motion.heave_omega
            t0 = time.perf_counter()
            r = sweep.run(c, {"motion.heave_amplitude": [k * 9.81 / w**2 for k in KAPPAS]}, t_end=t_map)
            wall = time.perf_counter() - t0
            for m, k in enumerate(KAPPAS):
                t_reached = float(r.batch.time[m][-1]) if len(r.batch.time[m]) else 0.0
                esc = int(r.batch.diagnostics[m]["escaped"][-1]) if len(r.batch.time[m]) else 0
                finite = all(np.all(np.isfinite(np.asarray(v[m], float))) for v in r.batch.probes.values())
                assert finite, "a probe history holds a non-finite value"
                rows.append((l0, dt, k, SHORT[int(r.batch.status[m])], t_reached, esc, f"{wall:.0f} s wall (batch)"))
    return rows


def long_run(case, t_end, label):
    setup = case.build()
    scene, model, probes = setup.scene, setup.model, setup.probes
    sim = Simulation(setup, case.time.chunk_steps)
    state = setup.start
    nf = scene.n_fluid
    l0 = scene.l0
    solver = model.solver
    n0 = model.density_ref.n0
    g = case.gravity

    @jit
    def figures(state, idx):
        p = ops.pairs(ops.out_of_reach(state.position, ~state.escaped, model.escape_reach), idx[:nf], l0, solver.operators.re_density * l0,
                      solver.operators.re_laplacian * l0, solver.operators.kernel)
        n = ops.number_density(p.w_density)
        active = ~state.escaped[:nf]
        volume = jnp.sum(jnp.where(active, jnp.minimum(n0 / jnp.maximum(n, 1e-12), 1.0), 0.0)) / nf
        z = state.position[:nf, -1]
        level = jnp.sum(jnp.where(active, z, 0.0)) / jnp.maximum(jnp.sum(active), 1)
        energy = jnp.sum(jnp.where(active, 0.5 * jnp.sum(state.velocity[:nf] ** 2, -1) + g * z, 0.0)) / nf
        return volume, level, energy

    nb0 = sim.model.neighbors.allocate(state.position)
    v0, z0, e0 = (float(x) for x in figures(state, nb0.idx))
    series = []

    def on_chunk(chunk):
        v, z, e = (float(x) for x in figures(chunk.state, chunk.neighbors.idx))
        series.append((float(chunk.state.time), v, z, e, int(np.sum(np.asarray(chunk.state.escaped)))))

    t0 = time.perf_counter()
    r = sim.run(t_end=t_end, state=state, on_chunk=on_chunk)
    wall = time.perf_counter() - t0
    s = np.asarray(series)
    return {"label": label, "status": r.message, "wall": wall, "t": s[:, 0], "volume": s[:, 1] / v0,
            "level": (s[:, 2] - z0) / l0, "energy": s[:, 3] - e0, "escaped": s[:, 4], "n_fluid": nf,
            "steps": int(r.state.step), "max_speed": float(np.max(r.diagnostics["max_speed"]))}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-map", type=float, default=5.0)
    ap.add_argument("--t-long", type=float, default=60.0)
    ap.add_argument("--skip-long", action="store_true")
    variants.add_arguments(ap)
    args = ap.parse_args()
    out, sets = variants.results_dir(RESULTS, args.tag), args.sets
    device = f"{jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), jax {jax.__version__}"
    RESULTS.mkdir(exist_ok=True)
    made = variants.flags(args)
    md = ["# Stability at the extremes", "", f"Measured by `benchmarks/stability.py{made}` on {device}.", "",
          f"## Envelope: parametric-2d, {args.t_map:g} s per member", "",
          "| l0 [m] | dt [s] | kappa_v | outcome | t reached [s] | escaped | note |", "|---|---|---|---|---|---|---|"]
    rows = envelope(args.t_map, sets)
    for l0, dt, k, outcome, t, esc, note in rows:
        md.append(f"| {l0} | {dt:.4g} | {k} | {outcome} | {t:.3g} | {esc} | {note} |")
    md += ["", "Causes: " + "; ".join(f"{SHORT[c]}: {CAUSES[c]}" for c in CAUSES), ""]
    (out / "stability.md").write_text("\n".join(md) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    colours = {"completed": "tab:green", "Courant": "tab:orange", "escaped": "tab:purple", "CG failed": "tab:red",
               "non-finite": "k", "refused": "0.7"}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, l0 in zip(axes, (0.05, 0.025)):
        for r in rows:
            if r[0] == l0:
                ax.scatter(r[1] / (2e-3 * l0 / 0.02), r[2], c=colours[r[3]], s=120, marker="s")
                ax.annotate(f"{r[4]:.2g}s", (r[1] / (2e-3 * l0 / 0.02), r[2]), fontsize=7, ha="center", va="bottom",
                            xytext=(0, 7), textcoords="offset points")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("dt / (2e-3 s x l0 / 0.02 m)")
        ax.set_title(f"l0 = {l0} m ({int(round(0.2 / l0))} layers deep)", fontsize=9)
    axes[0].set_ylabel("kappa_v")
    for name, col in colours.items():
        axes[1].scatter([], [], c=col, marker="s", label=name)
    axes[1].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"stable envelope, parametric-2d, {args.t_map:g} s (label: time reached)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "stability_map.png", dpi=110)
    plt.close(fig)

    if not args.skip_long:
        md += [f"## Long runs: {args.t_long:g} s at l0 = 0.02 m", "",
               "| run | outcome | steps | wall s | fluid | escaped | level drift [l0] (end; max abs) | "
               "V/V0 (end; min) | energy change [J/kg] (end) | max speed [m/s] |", "|---|---|---|---|---|---|---|---|---|---|"]
        runs = [long_run(casefile.apply_sets(cases.get("still-water-2d"), ["time.settle=1.0", *sets]), args.t_long,
                         "still water"),
                long_run(casefile.apply_sets(cases.get("parametric-2d"), sets), args.t_long, "parametric, kappa_v = 0.4")]
        for r in runs:
            md.append(f"| {r['label']} | {r['status']} | {r['steps']} | {r['wall']:.0f} | {r['n_fluid']} | "
                      f"{int(r['escaped'][-1])} | {r['level'][-1]:+.3f}; {np.abs(r['level']).max():.3f} | "
                      f"{r['volume'][-1]:.4f}; {r['volume'].min():.4f} | {r['energy'][-1]:+.4f} | {r['max_speed']:.3g} |")
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
        for r in runs:
            axes[0].plot(r["t"], r["level"], label=r["label"])
            axes[1].plot(r["t"], r["volume"], label=r["label"])
            axes[2].plot(r["t"], r["energy"], label=r["label"])
        for ax, lab in zip(axes, ("mean level drift [l0]", "V / V0 (number density)", "energy change [J/kg]")):
            ax.set_xlabel("t [s]")
            ax.set_ylabel(lab)
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "stability_long.png", dpi=110)
        plt.close(fig)
    (out / "stability.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
