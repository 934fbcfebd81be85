"""Start-up: how long a `jaxmps run` takes before it steps, the first time and again.

    .venv/bin/python benchmarks/startup.py [--case dam-break-2d] [--set scene.l0=0.04 ...] [--repeats 3]

Each figure is a fresh process (the way a user starts a run), medians of `repeats`:
- imports: `import jax` alone; jax-md's package (`import jax_md`, which loads every jax-md module);
  `jaxmps.neighbors`, which loads jax-md's partition and space only.
- `jaxmps run` of the case with a new, empty compilation cache (first run) and again with the
  cache that run filled (second run): the time from process start to the end of the first chunk
  (the CLI reports it), and the whole command's wall time with and without the PNG plots.
Writes benchmarks/results/startup.md.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def wall(cmd, env=None, cwd=None):
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{cmd}: {r.stderr[-2000:]}")
    return time.perf_counter() - t0, r.stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="dam-break-2d")
    ap.add_argument("--set", action="append", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    sets = args.set or ["scene.l0=0.04", "time.dt=1e-3", "time.t_end=0.4"]
    py = sys.executable
    rows = []
    for label, code in (("import jax", "import jax"), ("import jax_md (the whole package)", "import jax_md"),
                        ("import jaxmps.neighbors (jax-md's partition and space)", "import jaxmps.neighbors")):
        rows.append((label, statistics.median(wall([py, "-c", code])[0] for _ in range(args.repeats))))
    first, second, total_plots, total_no_plots = [], [], [], []
    base = [py, "-m", "jaxmps", "run", args.case, *sum((["--set", s] for s in sets), []), "--quiet"]
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as d:
            env = dict(os.environ, JAXMPS_CACHE_DIR=str(Path(d) / "cache"))
            for k, store in ((0, first), (1, second)):
                t, out = wall([*base, "-o", f"{d}/run{k}", "--no-plots"], env)
                store.append(float(re.search(r"done ([0-9.]+) s after start", out).group(1)))
                (total_no_plots if k else []).append(t)
            t, _ = wall([*base, "-o", f"{d}/run2"], env)
            total_plots.append(t)
    rows += [("first run: first chunk done after", statistics.median(first)),
             ("second run (cache filled): first chunk done after", statistics.median(second)),
             ("second run, whole command, no plots", statistics.median(total_no_plots)),
             ("second run, whole command, with the three PNG plots", statistics.median(total_plots))]
    out = Path(__file__).parent / "results" / "startup.md"
    lines = ["# Start-up of a run", "", f"`{' '.join(['jaxmps run', args.case, *sum((['--set', s] for s in sets), [])])}`: "
             f"seconds from process start, medians of {args.repeats} fresh processes (2-core CPU; "
             f"benchmarks/startup.py). The first chunk is `time.chunk_steps` steps.", "",
             "| what | s |", "|---|---|"] + [f"| {label} | {t:.2f} |" for label, t in rows]
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
