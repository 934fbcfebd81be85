"""Why the default Faraday case does not grow at l0 = 0.04 m: the lattice's depth and the damping.

    .venv/bin/python benchmarks/faraday_coarse.py [--l0 0.04] [--t-end 30]

faraday-validation-probe-2d (omega_v = 2 omega_1 of the case's h = 0.2 m, kappa_v = 0.14) at `--l0`
(dt scaled with l0), on the default walls (wall particles) and on planes with the surface excess
at the atmosphere, each at the case's dt and at a quarter of it, each forced as shipped and at
twice omega_1 of the scene's own still level (`Scene.still_level`: at 0.04 m five whole layers
hold 0.181-0.186 m of water, not 0.2 m). `detuning` is omega_v / 2 less omega_1 of the still
level, the forcing's distance from the model tank's resonance, against the tongue's half-width
kappa_v omega_1 / 4. Read: the side column's envelope growth from 5 s and the averaged-Mathieu
(Floquet) fit with its drive, damping and detuning (`faraday_3d_slab.read`), and the peak in the
last 5 s. Writes benchmarks/results/faraday_coarse.md.
"""
from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np

from jaxmps import casefile, cases, theory
from jaxmps.simulation import Simulation

sys.path.insert(0, str(Path(__file__).parent))
from faraday_3d_slab import read  # noqa: E402

HERE = Path(__file__).parent
WALLS = (("wall particles (default)", []),
         ("planes, excess at the atmosphere", ['scene.walls="planes"', 'solver.method.surface_virtual_excess="atmosphere"']))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--l0", type=float, default=0.04)
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--out", default=str(HERE / "results" / "faraday_coarse.md"))
    a = ap.parse_args()
    shipped = cases.get("faraday-validation-probe-2d").at_resolution(a.l0)
    B, h = shipped.scene.tank[0], shipped.scene.depth
    w1 = theory.omega_n(1, B, h)
    kappa = shipped.motion.heave_amplitude * shipped.motion.heave_omega ** 2 / theory.G
    lines = ["# The default Faraday case on a coarse lattice: its depth and its damping (2D, float32, CPU)", "",
             f"Made by `.venv/bin/python {' '.join(['benchmarks/faraday_coarse.py', *sys.argv[1:]])}` on "
             f"{datetime.date.today()}, {platform.machine()}, Python {platform.python_version()}; l0 = {a.l0} m, "
             f"{a.t_end:g} s; omega_1 = {w1:.4f} rad/s at h = {h} m, tongue half-width kappa_v omega_1 / 4 = "
             f"{kappa * w1 / 4:.3f}. What each column is: the docstring of benchmarks/faraday_coarse.py.", "",
             "| walls | dt [s] | forced at | still level [m] | detuning [rad/s] | envelope growth [1/s] | Floquet growth "
             "(drive / damping / detuning) | peak, last 5 s [mm] | wall s |", "|---|---|---|---|---|---|---|---|---|"]
    for label, sets in WALLS:
        # the still level is the scene's alone (walls and l0), not the step's or the forcing's
        level = casefile.apply_sets(shipped, sets).build_parts()[0].still_level
        w_level = theory.omega_n(1, B, level)
        for dt in (shipped.time.dt, shipped.time.dt / 4):
            for own in (False, True):
                case = casefile.apply_sets(shipped, [*sets, f"time.dt={dt}", f"time.t_end={a.t_end}"])
                if own:  # the same kappa_v at the model tank's own resonance
                    a_v = kappa * theory.G / (2 * w_level) ** 2
                    case = casefile.apply_sets(case, [f"motion.heave_omega={2 * w_level}", f"motion.heave_amplitude={a_v}",
                                                      f"motion.sway_omega={w_level}"])
                t0 = time.perf_counter()
                setup = case.build()
                r = Simulation(setup).run(t_end=case.time.t_end, state=setup.start)
                wall = time.perf_counter() - t0
                m = read(case, r.time, np.asarray(r.probes["side-column"]))
                detuning = case.motion.heave_omega / 2 - w_level
                where = "2 omega_1 of the still level" if own else "2 omega_1 of h (as shipped)"
                status = "" if r.ok else f" (stopped: {r.message})"
                lines.append(f"| {label}{status} | {dt:g} | {where} | {level:.4f} | {detuning:+.3f} | {m['growth']:+.3f} | "
                             f"{m['floquet']:+.3f} ({m['drive']:.3f} / {m['damping']:+.3f} / {m['detuning']:+.3f}) | "
                             f"{m['peak_mm']:.2f} | {wall:.0f} |")
                print(lines[-1], flush=True)
    Path(a.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
