"""The paper's validation-mushroom case in 2D with and without surface tension: how does the
splash differ? (The paper's Fig. 3 discusses the mushroom-shaped jets and their droplets.)

    .venv/bin/python benchmarks/splash_surface_tension.py [--t-end 20] [--sigma 0.0728]

Per chunk: the highest fluid particle above still water, and the number of detached particles
(a fluid particle with fewer than 2 neighbours within 2.1 l0: a droplet of one or two particles).
Writes benchmarks/results/splash_surface_tension.md. At the CPU resolution (l0 = 0.02 m) water's
capillary length (2.7 mm) is far below a particle spacing, so little difference is expected
there: the benchmark says how little, and the same script runs the 3D case with --case.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from jaxmps import cases
from jaxmps.scene import FLUID


def run(case, t_end):
    scene = case.build_scene()
    fluid = scene.kind == FLUID
    l0 = scene.l0
    rec = []

    def on_chunk(chunk):
        r = np.asarray(chunk.state.position)[fluid]
        top = float(r[:, -1].max()) + 0.5 * l0 - scene.still_level
        d = np.linalg.norm(r[:, None, :] - r[None, :, :], axis=-1) if len(r) <= 4000 else None
        detached = int(((d < 2.1 * l0).sum(1) - 1 < 2).sum()) if d is not None else -1
        rec.append((float(chunk.time[-1]), top, detached))

    t0 = time.perf_counter()
    result = case.run(t_end, on_chunk=on_chunk)
    return result, np.array(rec), time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="faraday-validation-mushroom-2d")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--sigma", type=float, default=0.0728)
    args = ap.parse_args()
    base = cases.get(args.case)
    rows = []
    for sigma in (0.0, args.sigma):
        c = base.override({"fluid.surface_tension": sigma})
        result, rec, wall = run(c, args.t_end)
        late = rec[:, 0] > args.t_end / 2
        rows.append((sigma, result.message, rec[:, 1].max(), rec[late, 1].mean(), rec[:, 2].max(), rec[late, 2].mean(),
                     wall))
        print(rows[-1], flush=True)
    out = Path(__file__).parent / "results" / "splash_surface_tension.md"
    lines = [f"# Splash with and without surface tension: {args.case}", "",
             f"Command: `.venv/bin/python benchmarks/splash_surface_tension.py --case {args.case} "
             f"--t-end {args.t_end} --sigma {args.sigma}`", "",
             "| sigma [N/m] | status | highest particle, max [m] | highest, mean of 2nd half [m] | "
             "detached particles, max | detached, mean of 2nd half | wall time [s] |",
             "|---|---|---|---|---|---|---|"]
    for sigma, msg, top, top_late, det, det_late, wall in rows:
        lines.append(f"| {sigma} | {msg} | {top:.3f} | {top_late:.3f} | {det} | {det_late:.1f} | {wall:.0f} |")
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
