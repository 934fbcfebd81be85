"""Quiet still water: the spurious flow and the pressure of a tank at rest, by scheme and spacing.

    .venv/bin/python benchmarks/still_water.py [--quick] [--l0 0.02 0.01] [--set KEY=VALUE ...]
    .venv/bin/python benchmarks/still_water.py --case still-water-3d --l0 0.02

still-water-2d (1 m x 0.2 m of water at rest, dt 2 ms at l0 = 0.02 m, scaled with l0; or
`--case still-water-3d`, 0.2 m x 0.2 m x 0.1 m, written to results/still_water_3d.md), settled
for `--settle` seconds (damped steps, simulate.settle), then run for `--duration` seconds (5).
Over the late half of the run (the reference: water at rest, hydrostatic pressure):
- max speed: the largest particle speed of any step, over sqrt(g h) (target: under 1%);
- mean flow: the particles' rms speed averaged over the steps, over sqrt(g h) (target 0.3%);
- bottom pressure: the time-averaged pressure of the bottom wall particles at the centre against
  rho g (h + l0/2), h the scene's still level (scene.still_level: the fluid's volume over the
  floor; the case's 0.2 m for the square lattice) (target 2%);
- step-to-step: the rms change of that pressure from one step to the next, over its mean (3%);
- CG: the mean number of iterations of the pressure solve;
- growth: the max speed's change from the first to the last quarter of the late half (a
  drift that a 5 s run has not yet shown at its end).
Where the fastest particle is at the end (depth below the still level, distance from the
nearest side wall, in l0) says which part of the tank moves.
Rows: the stable scheme and the paper's at each `--l0` (in 3D also the stable scheme on the fcc
lattice), each on wall particles and on walls as planes (`scene.walls`; in 2D also the square lattice on planes); `--set` adds assignments to every row
(e.g. time.settle=3). `--quick`: l0 = 0.04 m, 2 s. Writes benchmarks/results/still_water.md.
"""
from __future__ import annotations

import argparse
import datetime
import math
import pathlib
import platform
import sys

import jax
import jax.numpy as jnp
import numpy as np

import accuracy  # benchmarks/accuracy.py: timed_run
from jaxmps import casefile, cases
from jaxmps import probes as pb

HERE = pathlib.Path(__file__).parent
G = 9.81
PARTICLES = 'scene.walls="particles"'
SCHEMES = [("stable", ['solver.method.scheme="stable"', PARTICLES]), ("paper", ['solver.method.scheme="paper"', PARTICLES]),
           ("stable, fcc packing", ['solver.method.scheme="stable"', 'solver.method.packing="fcc"', PARTICLES]),
           ("stable, planes", ['solver.method.scheme="stable"', 'scene.walls="planes"']),
           ("stable, square, planes", ['solver.method.scheme="stable"', 'solver.method.packing="square"',
                                       'scene.walls="planes"']),
           ("stable, fcc packing, planes", ['solver.method.scheme="stable"', 'solver.method.packing="fcc"',
                                            'scene.walls="planes"']),
           ("paper, planes", ['solver.method.scheme="paper"', 'scene.walls="planes"'])]
ROWS = {"still-water-2d": ["stable", "paper", "stable, planes", "stable, square, planes", "paper, planes"],
        "still-water-3d": ["stable", "paper", "stable, fcc packing", "stable, planes", "stable, fcc packing, planes",
                           "paper, planes"]}


def rms_speed(scene):
    nf = scene.n_fluid
    return pb.Probe("rms-speed", lambda st: jnp.sqrt(jnp.mean(jnp.sum(st.velocity[:nf] ** 2, axis=1))), "m/s")


def measure(assignments, l0, settle_s, duration, name="still-water-2d"):
    base = cases.get(name).at_resolution(l0)
    case = casefile.apply_sets(base, [f"time.settle={settle_s}", *assignments])
    scene, r, _, seconds = accuracy.timed_run(case, duration, [rms_speed])
    h = scene.still_level
    c = math.sqrt(G * h)
    late = r.time > duration / 2
    speed = r.diagnostics["max_speed"][late]
    p = r.probes["bottom-centre"][late]
    exact = case.fluid.density * G * (h + l0 / 2)
    q = len(speed) // 4
    nf = scene.n_fluid
    x, u = np.asarray(r.state.position[:nf]), np.asarray(r.state.velocity[:nf])
    k = int(np.argmax(np.linalg.norm(u, axis=1)))
    size = np.asarray(case.scene.tank[:-1])
    return {"ok": r.ok, "message": r.message, "fluid": nf, "steps": len(r.time), "seconds": seconds,
            "max speed": speed.max() / c, "mean flow": r.probes["rms-speed"][late].mean() / c,
            "bottom pressure": p.mean() / exact - 1,
            "step-to-step": np.sqrt(np.mean(np.diff(p) ** 2)) / p.mean(),
            "cg": float(np.mean(r.diagnostics["cg_iterations"][late])),
            "growth": (speed[-q:].mean() - speed[:q].mean()) / c,
            "fastest depth": (h - x[k, -1]) / l0, "fastest wall": np.minimum(x[k, :-1], size - x[k, :-1]).min() / l0}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--case", default="still-water-2d", choices=["still-water-2d", "still-water-3d"])
    ap.add_argument("--l0", type=float, nargs="+", default=[0.02, 0.01])
    ap.add_argument("--settle", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--schemes", nargs="+", help="rows by name (default: stable, paper; in 3D also the fcc packing)")
    ap.add_argument("--out")
    a = ap.parse_args()
    out = a.out or str(HERE / "results" / ("still_water.md" if a.case == "still-water-2d" else "still_water_3d.md"))
    l0s, duration = ([0.04], 2.0) if a.quick else (a.l0, a.duration)
    schemes = a.schemes or ROWS[a.case]
    rows = []
    for l0 in l0s:
        for name, sets in SCHEMES:
            if name not in schemes:
                continue
            m = measure([*sets, *a.sets], l0, a.settle, duration, a.case)
            rows.append((name, l0, m))
            print(name, l0, {k: (round(v, 5) if isinstance(v, float) else v) for k, v in m.items()}, flush=True)
    lines = [f"# Still water at rest: spurious flow and pressure ({a.case}, float32)", "",
             f"Made by `.venv/bin/python benchmarks/still_water.py {' '.join(sys.argv[1:])}` on {datetime.date.today()}, {platform.machine()}, jax {jax.__version__}; settled "
             f"{a.settle} s, then {duration} s; figures over the late half. Targets: max speed 1%, mean flow "
             "0.3% of sqrt(g h); bottom pressure within 2% of rho g (h + l0/2), step-to-step under 3%. "
             "What each column is: the docstring of benchmarks/still_water.py.", "",
             "| scheme | l0 m | fluid | max speed % | mean flow % | growth % | bottom p % | step-to-step % | CG | "
             "fastest: depth / wall (l0) | s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, l0, m in rows:
        fail = "" if m["ok"] else f" (stopped: {m['message']})"
        lines.append(f"| {name}{fail} | {l0} | {m['fluid']} | {100 * m['max speed']:.2f} | {100 * m['mean flow']:.2f} | "
                     f"{100 * m['growth']:+.2f} | {100 * m['bottom pressure']:+.2f} | {100 * m['step-to-step']:.2f} | "
                     f"{m['cg']:.1f} | {m['fastest depth']:.1f} / {m['fastest wall']:.1f} | {m['seconds']:.0f} |")
    pathlib.Path(out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
