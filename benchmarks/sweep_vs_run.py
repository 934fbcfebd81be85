"""A CPU sweep's member against the same run alone, whole processes:

    .venv/bin/python benchmarks/sweep_vs_run.py [--case parametric-2d] [--l0 0.04] [--t-end 4] [--rounds 3]

`jaxmps run CASE` and `jaxmps sweep CASE --omega W:W:1 --omega-unit rad/s` (one member at the
case's own heave frequency: the same run) are started in turn, `--rounds` times each after one
warm-up round of each (which fills the persistent compilation cache, as a user's second run
finds it). Reported: the wall time of each process, the stepping time each prints, and their
medians' ratios (run over sweep: above 1, the sweep member is the faster). Writes
benchmarks/results/sweep_vs_run.md.
"""
from __future__ import annotations

import argparse
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent


def timed(cmd):
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stdout}\n{r.stderr}")
    # `jaxmps run`: "(N steps in X s...)"; `jaxmps sweep`: "... stopped early (X s)"
    m = re.search(r"steps in ([0-9.]+) s", r.stdout) or re.search(r"stopped early \(([0-9.]+) s\)", r.stdout)
    return wall, float(m.group(1))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="parametric-2d")
    ap.add_argument("--l0", type=float, default=0.04)
    ap.add_argument("--t-end", type=float, default=4.0)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    sys.path.insert(0, str(HERE.parent))
    from jaxmps import cases
    case = cases.get(args.case).at_resolution(args.l0)
    omega = case.motion.heave_omega
    sets = ["--set", f"scene.l0={args.l0}", "--set", f"time.dt={case.time.dt}", "--set", f"time.t_end={args.t_end}"]
    jaxmps = [sys.executable, "-m", "jaxmps"]
    rows = {"run": [], "sweep": []}
    with tempfile.TemporaryDirectory() as tmp:
        cmds = {"run": [*jaxmps, "run", args.case, *sets, "-o", f"{tmp}/run", "--quiet", "--no-plots"],
                "sweep": [*jaxmps, "sweep", args.case, *sets, "--omega", f"{omega}:{omega}:1", "--omega-unit", "rad/s",
                          "-o", f"{tmp}/sweep", "--quiet"]}
        for name, cmd in cmds.items():  # warm-up: the persistent cache
            timed(cmd)
        for _ in range(args.rounds):
            for name, cmd in cmds.items():
                rows[name].append(timed(cmd))
                print(name, rows[name][-1], flush=True)
    med = {k: (statistics.median(w for w, _ in v), statistics.median(s for _, s in v)) for k, v in rows.items()}
    lines = ["# A sweep's member against the same run alone (whole processes)", "",
             f"Made by `.venv/bin/python benchmarks/sweep_vs_run.py --case {args.case} --l0 {args.l0} --t-end "
             f"{args.t_end} --rounds {args.rounds}` on {platform.processor() or platform.machine()}, Python "
             f"{platform.python_version()}; each command {args.rounds} times in turn after a warm-up round of each "
             "(persistent compilation cache filled). `stepping` is what each command prints for its steps.", "",
             "| command | wall s (each round) | stepping s (each round) | median wall s | median stepping s |",
             "|---|---|---|---|---|"]
    for k, v in rows.items():
        lines.append(f"| jaxmps {k} | {' / '.join(f'{w:.1f}' for w, _ in v)} | {' / '.join(f'{s:.1f}' for _, s in v)} "
                     f"| {med[k][0]:.1f} | {med[k][1]:.1f} |")
    lines += ["", f"Run over sweep, medians: {med['run'][0] / med['sweep'][0]:.3f} (wall), "
              f"{med['run'][1] / med['sweep'][1]:.3f} (stepping): above 1, the sweep member is the faster."]
    out = HERE / "results" / "sweep_vs_run.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
