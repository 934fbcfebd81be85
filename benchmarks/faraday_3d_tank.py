"""The paper's Fig. 4 case in its full 3D tank (1 m x 1 m, h = 0.2 m) at a CPU's l0: a run that
resumes where it stopped, then its growth against Mathieu's.

    .venv/bin/python benchmarks/faraday_3d_tank.py [--l0 0.02] [--t-end 30] [--run-dir DIR]

faraday-validation-probe-3d (omega_v = 2 omega_1, a_v = 0.02 m, kappa_v = 0.14; walls as planes,
its default) at `--l0` (dt scaled from the case's 1 ms at 0.01 m), run with `run_file.run_to_file`
into `--run-dir` (default results/faraday-3d-tank-<l0>/ at the project's root, outside git: the
run file holds every chunk's restart state). At 25,000 particles and about 0.34 s a step the
30 s take about 1.5 hours on 2 cores: an interrupt (Ctrl-C) keeps every completed chunk, and
the same command continues the run from there, so it can be run in parts. Read, as in
benchmarks/faraday_3d_slab.py, from whatever the run holds: the side column's (x = 0.1 m, the
mode-(1,0) crest) envelope slope from 5 s and the Floquet fit, against Mathieu's undamped
kappa_v omega_1 / 4; probe 1 (the tank's centre, the paper's probe) beside it; ms per step of
this invocation's part (its chunks after the first, so no compile). Writes
benchmarks/results/faraday_3d_tank.md.
"""
from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import h5py
import numpy as np
from faraday_3d_slab import read  # benchmarks/: these scripts run from this folder

from jaxmps import casefile, cases
from jaxmps.run_file import Interrupted, run_to_file

HERE = Path(__file__).parent


def tank(l0, t_end):
    return casefile.apply_sets(cases.get("faraday-validation-probe-3d"),
                               [f"scene.l0={l0}", f"time.dt={0.001 * l0 / 0.01:g}", f"time.t_end={t_end}"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--run-dir", default=None, help="the run's folder (default results/faraday-3d-tank-<l0>/)")
    a = ap.parse_args()
    case = tank(a.l0, a.t_end)
    out = Path(a.run_dir or HERE.parent / "results" / f"faraday-3d-tank-{a.l0:g}")
    path = out / "run.h5"
    resume = path.is_file()
    t0 = time.perf_counter()
    interrupted = None
    try:
        report = run_to_file(case, out, resume=resume, plots=False)
        steps_run = int(report.result.state.step) - report.start_step
        first = report.first_chunk_seconds
    except Interrupted as e:
        interrupted, steps_run, first = str(e), None, None
    wall = time.perf_counter() - t0
    with h5py.File(path, "r") as f:
        t = f["probes/time"][()]
        side, centre = f["probes/side-column"][()], f["probes/probe-1-column"][()]
        fluid = int(np.sum(f["kind"][()] == 0))
        status = f.attrs.get("status_message", "?")
    m, c = read(case, t, side), read(case, t, centre)
    chunk = case.time.chunk_steps
    # this part's steps after its first chunk, timed from that chunk (compile and settling before it)
    ms = (1e3 * (wall - first) / (steps_run - chunk) if steps_run and first is not None and steps_run > chunk
          else float("nan"))
    lines = ["# The paper's Fig. 4 case in its full 3D tank (float32, CPU)", "",
             f"Made by `.venv/bin/python benchmarks/faraday_3d_tank.py {' '.join(sys.argv[1:])}` on "
             f"{datetime.date.today()}, {platform.machine()}, Python {platform.python_version()}; l0 = {a.l0} m, "
             f"dt = {case.time.dt:g} s, {fluid} fluid particles on planes. What each column is: the docstring of "
             "benchmarks/faraday_3d_tank.py.", "",
             f"The run holds t = 0..{t[-1]:.3f} s of {a.t_end:g} s ({status}"
             + (f"; this part was interrupted: {interrupted}" if interrupted else "") + ").", "",
             "| probe | growth from 5 s [1/s] | / Mathieu (undamped) | Floquet growth [1/s] | drive | damping | "
             "detuning [rad/s] | peak, last 5 s [mm] |", "|---|---|---|---|---|---|---|---|"]
    for name, r in (("side column (x = 0.1 m)", m), ("probe 1 column (the centre)", c)):
        lines.append(f"| {name} | {r['growth']:+.3f} | {r['growth'] / r['mathieu']:.2f} | {r['floquet']:+.3f} | "
                     f"{r['drive']:.3f} | {r['damping']:+.3f} | {r['detuning']:+.3f} | {r['peak_mm']:.2f} |")
    lines += ["", f"Mathieu's undamped rate kappa_v omega_1 / 4 = {m['mathieu']:.3f} 1/s. This part: "
              f"{steps_run if steps_run is not None else '-'} steps in {wall:.0f} s"
              + (f", {ms:.0f} ms a step after its first chunk" if np.isfinite(ms) else "") + ".", ""]
    (HERE / "results" / "faraday_3d_tank.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
