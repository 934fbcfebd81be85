"""The default Faraday case made 3D: its 1 m tank extruded across 0.2 m, against the 2D case.

    .venv/bin/python benchmarks/faraday_3d_slab.py [--t-end 20] [--walls planes particles] [--l0 0.02]
        [--set KEY=VALUE ...]

faraday-validation-probe (omega_v = 2 omega_1, a_v = 0.02 m, kappa_v = 0.14, the 0.2 mm sway for
2 s that seeds mode 1) in 2D as shipped, and in 3D in a 1.0 m x 0.2 m slab (h = 0.2 m, l0 = 0.02 m,
dt 2 ms: the 2D case's; the shipped faraday-validation-probe-slab-3d) on each wall model of
`--walls`, the probes on the slab's mid-plane.
Read: the side column's envelope growth rate from 5 s to the end (`analysis.envelope_growth_rate`)
and the growing exponent of the averaged Mathieu equation fitted to it
(`analysis.floquet_fit`, unbiased by the seed's decaying half; its drive beside it), each against
Mathieu's undamped kappa_v omega_1 / 4 and the 2D case's own, and its peak in the last 5 s. Writes benchmarks/results/faraday_3d_slab.md.
"""
from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np

from jaxmps import analysis, casefile, cases, theory
from jaxmps.simulation import Simulation

HERE = Path(__file__).parent


def slab(walls, l0, t_end):
    """The shipped slab case (faraday-validation-probe-slab-3d) on `walls`."""
    return casefile.apply_sets(cases.get("faraday-validation-probe-slab-3d"), [
        f"scene.l0={l0}", f"time.dt={0.002 * l0 / 0.02}", f'scene.walls="{walls}"', f"time.t_end={t_end}"])


def read(case, t, eta):
    """A Faraday record's growth against Mathieu's: the envelope's slope and the Floquet fit from
    5 s to the end (with its drive, damping and detuning), and its peak in the last 5 s."""
    w1 = theory.omega_n(1, case.scene.tank[0], case.scene.depth)
    kappa = case.motion.heave_amplitude * case.motion.heave_omega ** 2 / 9.81
    floquet = analysis.floquet_fit(t, eta, case.motion.heave_omega, (5.0, t[-1]))
    late = t > t[-1] - 5.0
    return dict(growth=analysis.envelope_growth_rate(t, eta, (5.0, t[-1])), floquet=floquet.growth,
                drive=floquet.drive, damping=floquet.damping, detuning=floquet.detuning,
                mathieu=theory.growth_rate(case.motion.heave_omega, w1, kappa),
                peak_mm=1e3 * float(np.abs(eta[late] - eta.mean()).max()))


def measure(label, case):
    t0 = time.perf_counter()
    setup = case.build()
    r = Simulation(setup).run(t_end=case.time.t_end, state=setup.start)
    wall = time.perf_counter() - t0
    status = "" if r.ok else f" (stopped: {r.message})"
    return dict(label=label + status, fluid=setup.scene.n_fluid, particles=setup.scene.n_particles, wall=wall,
                **read(case, r.time, np.asarray(r.probes["side-column"])))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--walls", nargs="+", default=["planes", "particles"])
    ap.add_argument("--set", action="append", default=[], dest="sets",
                    help="a case assignment for the 3D slab rows, e.g. solver.method.packing=\"fcc\" (repeatable)")
    ap.add_argument("--out", default=str(HERE / "results" / "faraday_3d_slab.md"))
    a = ap.parse_args()
    two = casefile.apply_sets(cases.get("faraday-validation-probe-2d").at_resolution(a.l0), [f"time.t_end={a.t_end}"])
    rows = [measure("2D, as shipped (wall particles)", two)]
    print(rows[-1], flush=True)
    for walls in a.walls:
        label = ", ".join([f"3D slab, {walls}", *a.sets])
        rows.append(measure(label, casefile.apply_sets(slab(walls, a.l0, a.t_end), a.sets)))
        print(rows[-1], flush=True)
    ref, ref_floquet = rows[0]["growth"], rows[0]["floquet"]
    lines = ["# The default Faraday case made 3D: a 1 m x 0.2 m slab against the 2D case (float32, CPU)", "",
             f"Made by `.venv/bin/python benchmarks/faraday_3d_slab.py {' '.join(sys.argv[1:])}` on "
             f"{datetime.date.today()}, {platform.machine()}, Python {platform.python_version()}; l0 = {a.l0} m, "
             f"{a.t_end} s. What each column is: the docstring of benchmarks/faraday_3d_slab.py.", "",
             "| run | fluid / particles | side growth from 5 s [1/s] | / Mathieu (undamped) | / 2D | Floquet growth from 5 s "
             "[1/s] (drive) | / Mathieu | / 2D | side peak, last 5 s [mm] | wall s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for m in rows:
        lines.append(f"| {m['label']} | {m['fluid']} / {m['particles']} | {m['growth']:+.3f} | "
                     f"{m['growth'] / m['mathieu']:.2f} | {m['growth'] / ref:.2f} | {m['floquet']:+.3f} ({m['drive']:.3f}) | "
                     f"{m['floquet'] / m['mathieu']:.2f} | {m['floquet'] / ref_floquet:.2f} | {m['peak_mm']:.2f} | {m['wall']:.0f} |")
    lines += ["", f"Mathieu's undamped rate kappa_v omega_1 / 4 = {rows[0]['mathieu']:.3f} 1/s.", ""]
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
