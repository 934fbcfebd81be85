"""The default Faraday case made 3D: its 1 m tank extruded across 0.2 m, against the 2D case.

    .venv/bin/python benchmarks/faraday_3d_slab.py [--t-end 30] [--walls planes] [--l0 0.02]
        [--set KEY=VALUE ...] [--no-paper-row]

faraday-validation-probe (omega_v = 2 omega_1, a_v = 0.02 m, kappa_v = 0.14, the 0.2 mm sway for
2 s that seeds mode 1) in 2D as shipped, and in 3D in a 1.0 m x 0.2 m slab (h = 0.2 m, l0 = 0.02 m:
the shipped faraday-validation-probe-slab-3d, its Laplacian at 3.1 l0 and dt 2.5 ms) on each wall
model of `--walls`, the probes on the slab's mid-plane; beside each, the same slab on the paper's
Laplacian radius (4.01 l0) at the 2D case's dt (2 ms), the speed trade side by side (dt scaled
with l0 in both).
Read: the side column's envelope growth rate from 5 s to the end (`analysis.envelope_growth_rate`)
and the growing exponent of the averaged Mathieu equation fitted to it
(`analysis.floquet_fit`, unbiased by the seed's decaying half; its drive beside it), each against
Mathieu's undamped kappa_v omega_1 / 4 and the 2D case's own, the same over the growth phase
alone (`read`), its peak in the last 5 s and in each 5 s, and the run's wall time (settling and
compile included) and `ms a step` (the run's wall time from its settled start, compile included,
over its steps). Writes the first section of benchmarks/results/faraday_3d_slab.md and keeps the
sections after it (other invocations', with `--out` to a scratch file and pasted).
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


# the paper's Laplacian radius at the 2D case's dt: what the shipped slab trades for its speed
PAPER_ROW = ("solver.operators.re_laplacian=4.01", "time.dt=0.002")


def slab(walls, l0, t_end, sets=()):
    """The shipped slab case (faraday-validation-probe-slab-3d) on `walls` at `l0` (dt scaled with
    it), with `sets` applied first."""
    case = casefile.apply_sets(cases.get("faraday-validation-probe-slab-3d"), sets)
    return casefile.apply_sets(case, [f"scene.l0={l0}", f"time.dt={case.time.dt * l0 / 0.02}", f'scene.walls="{walls}"',
                                      f"time.t_end={t_end}"])


def read(case, t, eta):
    """A Faraday record's growth against Mathieu's: the envelope's slope and the Floquet fit from
    5 s to the end (with its drive, damping and detuning), the same two over the growth phase
    alone (from 5 s until the record first reaches half its largest |eta|, at least to 10 s: a
    saturated wave's plateau is not growth), and its peak in the last 5 s and in each 5 s."""
    w1 = theory.omega_n(1, case.scene.tank[0], case.scene.depth)
    kappa = case.motion.heave_amplitude * case.motion.heave_omega ** 2 / 9.81
    floquet = analysis.floquet_fit(t, eta, case.motion.heave_omega, (5.0, t[-1]))
    late = t > t[-1] - 5.0
    size = np.abs(eta - eta.mean())  # |eta| about its mean: the phase's end and every peak
    phase = (5.0, max(float(t[np.argmax(size >= 0.5 * size.max())]), 10.0))
    return dict(phase_end=phase[1], phase_growth=analysis.envelope_growth_rate(t, eta, phase),
                phase_floquet=analysis.floquet_fit(t, eta, case.motion.heave_omega, phase).growth,
                growth=analysis.envelope_growth_rate(t, eta, (5.0, t[-1])), floquet=floquet.growth,
                drive=floquet.drive, damping=floquet.damping, detuning=floquet.detuning,
                mathieu=theory.growth_rate(case.motion.heave_omega, w1, kappa),
                peak_mm=1e3 * float(size[late].max()),
                peaks_mm=[1e3 * float(size[(t >= a) & (t < a + 5.0)].max(initial=0.0))
                          for a in np.arange(0.0, t[-1] - 2.5, 5.0)])  # whole 5-s windows (t[-1] rounds)


def measure(label, case):
    t0 = time.perf_counter()
    setup = case.build()
    sim = Simulation(setup)
    t1 = time.perf_counter()
    r = sim.run(t_end=case.time.t_end, state=setup.start)
    wall, steps = time.perf_counter() - t0, time.perf_counter() - t1
    status = "" if r.ok else f" (stopped: {r.message})"
    n_steps = int(round(case.time.t_end / case.time.dt))
    return dict(label=label + status, fluid=setup.scene.n_fluid, particles=setup.scene.n_particles, wall=wall,
                ms_step=1e3 * steps / n_steps, **read(case, r.time, np.asarray(r.probes["side-column"])))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--walls", nargs="+", default=["planes"])
    ap.add_argument("--no-paper-row", action="store_true", help="no row on the paper's Laplacian radius and dt")
    ap.add_argument("--set", action="append", default=[], dest="sets",
                    help="a case assignment for the 3D slab rows, e.g. solver.method.packing=\"fcc\" (repeatable)")
    ap.add_argument("--out", default=str(HERE / "results" / "faraday_3d_slab.md"))
    a = ap.parse_args()
    two = casefile.apply_sets(cases.get("faraday-validation-probe-2d").at_resolution(a.l0), [f"time.t_end={a.t_end}"])
    rows = [measure("2D, as shipped (wall particles)", two)]
    print(rows[-1], flush=True)
    for walls in a.walls:
        for base, name in [((), "as shipped"), *([] if a.no_paper_row else [(PAPER_ROW, "Laplacian 4.01 l0, the 2D case's dt")])]:
            label = ", ".join([f"3D slab, {walls}, {name}", *a.sets])
            rows.append(measure(label, casefile.apply_sets(slab(walls, a.l0, a.t_end, base), a.sets)))
            print(rows[-1], flush=True)
    ref = rows[0]  # the 2D case: every "/ 2D" column
    lines = ["# The default Faraday case made 3D: a 1 m x 0.2 m slab against the 2D case (float32, CPU)", "",
             f"Made by `.venv/bin/python benchmarks/faraday_3d_slab.py {' '.join(sys.argv[1:])}` on "
             f"{datetime.date.today()}, {platform.machine()}, Python {platform.python_version()}; l0 = {a.l0} m, "
             f"{a.t_end} s. What each column is: the docstring of benchmarks/faraday_3d_slab.py.", "",
             "| run | fluid / particles | side growth from 5 s [1/s] | / Mathieu (undamped) | / 2D | Floquet growth from 5 s "
             "[1/s] (drive) | / Mathieu | / 2D | growth phase: envelope / Floquet [1/s] | / 2D | side peak, last 5 s [mm] | "
             "side peak per 5 s [mm] | wall s | ms a step |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in rows:
        lines.append(f"| {m['label']} | {m['fluid']} / {m['particles']} | {m['growth']:+.3f} | "
                     f"{m['growth'] / m['mathieu']:.2f} | {m['growth'] / ref['growth']:.2f} | {m['floquet']:+.3f} ({m['drive']:.3f}) | "
                     f"{m['floquet'] / m['mathieu']:.2f} | {m['floquet'] / ref['floquet']:.2f} | "
                     f"{m['phase_growth']:+.3f} / {m['phase_floquet']:+.3f} (5-{m['phase_end']:.1f} s) | "
                     f"{m['phase_growth'] / ref['phase_growth']:.2f} / {m['phase_floquet'] / ref['phase_floquet']:.2f} | "
                     f"{m['peak_mm']:.2f} | "
                     f"{', '.join(f'{v:.2f}' for v in m['peaks_mm'])} | {m['wall']:.0f} | {m['ms_step']:.1f} |")
    lines += ["", f"Mathieu's undamped rate kappa_v omega_1 / 4 = {ref['mathieu']:.3f} 1/s.", ""]
    out = Path(a.out)
    kept = out.read_text() if out.exists() else ""
    kept = kept[kept.index("\n## ") + 1:] if "\n## " in kept else ""
    out.write_text("\n".join(lines) + "\n" + kept)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
