"""Dam break, 2D and 3D: what the right-wall pressure probe reads before, at and after the impact.

    .venv/bin/python benchmarks/dam_break_impact.py [--l0 0.02 0.01] [--t-end 1.0] [--label now]

The 2D case dam-break-2d (a 0.25 m x 0.5 m column in a closed 1.0 m x 0.6 m box) and its 3D
extrusion (0.2 m deep box). The right-wall probe (1.5 l0 about (1.0, 0.05)) reads the mean wall
pressure there. Reported: its reading while the wall is still dry (no fluid particle within the
Laplacian radius of the probe's wall particles), the time the front first touches the wall, the
impact peak and its time, in Pa and non-dimensionally as p / (rho g H) against t sqrt(g / H) with
H = 0.5 m the column height. The most negative fluid pressure written in the frames is reported
too (splash particles). Appended to benchmarks/results/dam_break_impact.md under `--label`.
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from jaxmps import cases, probes as pb
from jaxmps.scene import WALL
from jaxmps.simulation import Simulation

H, RHO, G = 0.5, 1000.0, 9.81


def case(dimension: int, l0: float):
    c = cases.get("dam-break-2d").at_resolution(l0)
    if dimension == 3:
        scene = dataclasses.replace(c.scene, dimension=3, tank=(1.0, 0.2, 0.6),
                                    blocks=(((0.0, 0.0, 0.0), (0.25, 0.2, 0.5)),))
        c = dataclasses.replace(c, scene=scene, probes=(cases.ProbeSpec("right-wall-pressure", "pressure",
                                                                        (1.0, 0.1, 0.05)),))
    return c


def measure(dimension: int, l0: float, t_end: float) -> dict:
    c = case(dimension, l0)
    scene, model, probes = c.build_parts()
    wall_pt = np.asarray(c.probes[0].position)
    sel = (scene.kind == WALL) & (np.linalg.norm(scene.position - wall_pt, axis=1) < 1.5 * l0)
    wall_r = scene.position[sel]
    reach = model.solver.operators.re_laplacian * l0
    nf = scene.n_fluid

    def gap(st):  # distance from the probe's wall particles to the nearest fluid particle
        import jax.numpy as jnp
        d2 = jnp.sum((st.position[:nf, None, :] - jnp.asarray(wall_r)[None]) ** 2, axis=-1)
        return jnp.sqrt(jnp.min(d2))

    def min_fluid_p(st):
        import jax.numpy as jnp
        return jnp.min(st.pressure[:nf])

    extra = [pb.Probe("gap", gap, "m"), pb.Probe("min_fluid_pressure", min_fluid_p, "Pa")]
    t0 = time.perf_counter()
    r = Simulation(model, c.time.chunk_steps, [*probes, *extra]).run(t_end=t_end)
    wall = time.perf_counter() - t0
    p, t, g = r.probes["right-wall-pressure"], r.time, r.probes["gap"]
    dry = g > reach
    touch = t[np.argmax(~dry)] if (~dry).any() else float("nan")
    k = int(np.argmax(p))
    return {"dimension": dimension, "l0": l0, "particles": scene.n_particles, "status": r.message,
            "dry_min": float(p[dry].min()) if dry.any() else float("nan"),
            "dry_max": float(p[dry].max()) if dry.any() else float("nan"),
            "touch": float(touch), "peak": float(p[k]), "peak_time": float(t[k]),
            "min_fluid_p": float(r.probes["min_fluid_pressure"].min()), "seconds": wall}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--l0", type=float, nargs="+", default=[0.02, 0.01])
    ap.add_argument("--l0-3d", type=float, nargs="*", default=[0.025])
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--t-end-3d", type=float, default=0.5)
    ap.add_argument("--label", default="current")
    args = ap.parse_args()
    rows = []
    for dimension, l0s, t_end in ((2, args.l0, args.t_end), (3, args.l0_3d, args.t_end_3d)):
        for l0 in l0s:
            rows.append(measure(dimension, l0, t_end))
            print(rows[-1], flush=True)
    scale, tscale = RHO * G * H, np.sqrt(G / H)
    lines = [f"\n## {args.label}\n",
             "| D | l0 m | particles | dry wall reads Pa (min / max) | front touches s | peak Pa | peak p/(rho g H) "
             "| peak t s | t sqrt(g/H) | lowest fluid p Pa | run s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for w in rows:
        lines.append(f"| {w['dimension']} | {w['l0']} | {w['particles']} | {w['dry_min']:.1f} / {w['dry_max']:.1f} "
                     f"| {w['touch']:.3f} | {w['peak']:.0f} | {w['peak'] / scale:.2f} | {w['peak_time']:.3f} "
                     f"| {w['peak_time'] * tscale:.2f} | {w['min_fluid_p']:.0f} | {w['seconds']:.0f} |")
        print(lines[-1], w["status"])
    out = Path(__file__).parent / "results" / "dam_break_impact.md"
    if not out.exists():
        out.write_text("# Dam break: the right-wall pressure probe\n\nWritten by benchmarks/dam_break_impact.py "
                       "(2-core CPU, float32). 2D: dam-break-2d at its own dt scaled with l0, to 1.0 s; 3D: the "
                       "same box extruded 0.2 m deep, to 0.5 s. `dry wall reads`: the probe while no fluid "
                       "particle is within the Laplacian radius (4.01 l0) of its wall particles.\n")
    with out.open("a") as f:
        f.write("\n".join(lines) + "\n")
    print(f"appended to {out}")


if __name__ == "__main__":
    main()
