"""Where a step's cost per particle grows with N: the step's stages (its named scopes) per row,
and the pressure solve's parts per row and iteration, on 2D still-water tanks of 2,500 to
100,000 particles.

    .venv/bin/python benchmarks/step_stages.py [--l0s L ...] [--out PATH]

Scenes: the still-water tank (1.0 m wide, 0.2 m deep, dt = l0 / 10), packed as the default scheme
packs it, settled 40 steps, then one step between rebuilds (the list allocated at the settled
positions, the coarse space the settling run kept). For each: the step's median wall time
(block_until_ready, after warm-up), then 10 steps under `jax.profiler.trace`, each XLA op summed
per step and assigned to the step stage whose `jax.named_scope` its op_name carries
(jaxmps/step.py); ops inside the pressure solve's loops are the CG iterations. At the end all the
sizes' steps are called in turn, each timed call right after an untimed one of the same size, so
that the cost per particle of every size is read under the same machine load. Op sums can exceed
the wall time (XLA runs some ops on both cores at once). The persistent compilation cache is off
(a cached executable keeps the op names of the program it was compiled from).

Then the solve's parts alone, on a system of the same tank (`jax.lax.fori_loop` of 20 applications,
timed in turn): the matrix-free product A x, the two-level preconditioner (deflated), and of the latter the
deflation's transposed product (A P)^T z (a scatter over the cell-offset layout) and the coarse
solve. Writes benchmarks/results/step_stages.md (or --out).
"""
from __future__ import annotations

import argparse
import collections
import os
import platform
import statistics
import sys
import time
from fractions import Fraction
from pathlib import Path

os.environ.setdefault("JAXMPS_CACHE_DIR", "off")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from jax import lax  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
import timing  # noqa: E402
from step_profile import op_names, profile  # noqa: E402

from jaxmps import operators as ops  # noqa: E402
from jaxmps.coarse_grid import coarse_grid_for  # noqa: E402
from jaxmps.params import of_model  # noqa: E402
from jaxmps import pressure as ppe  # noqa: E402
from jaxmps import scene as sc  # noqa: E402
from jaxmps.compile import jit  # noqa: E402
from jaxmps.config import Solver
from jaxmps.params import Fluid  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402
from jaxmps.step import coarse_reach, make_model  # noqa: E402

STAGES = ("neighbour_update", "explicit_forces", "number_density_and_surface", "source", "assembly",
          "coarse_space", "pressure_solve", "correction")
REPEATS = 20  # applications per timed call of the solve's parts


def stage_of(op_name: str) -> str:
    for stage in STAGES:
        if f"/{stage}/" in op_name:
            return "CG loop" if stage == "pressure_solve" and "while" in op_name else stage
    return "other"


def solve_parts(model, state, neighbors):
    """ns per row of one application of the product, the preconditioner, and two of its parts, on
    the system of the settled positions (its surface rows closed by their flags: the cost of a
    product does not depend on the closure)."""
    scene, solver = model.scene, model.solver
    l0, m = scene.l0, scene.n_rows
    r = state.position
    pr = ops.pairs(r, neighbors.idx[:m, :neighbors.laplacian_slots], l0, solver.operators.re_density * l0,
                   solver.operators.re_laplacian * l0, solver.operators.kernel)
    n_lap = ops.number_density(pr.w_laplacian)
    surface = state.surface[:m].astype(r.dtype)
    grid = coarse_grid_for(scene, solver)
    dry = ppe.dry_wall_rows(pr.index, pr.w_laplacian, scene.n_fluid)
    system = ppe.assemble(pr.index, pr.w_laplacian, surface, n_lap, model.laplacian_ref.n0,
                          grid.aggregate(r[:m]), dry, solver.virtual_weight)
    space = ppe.coarse_space(system, grid, coarse_reach(model, grid), True)
    n_cells = space.inverse.shape[0] * space.inverse.shape[1]
    x = jax.random.normal(jax.random.PRNGKey(0), (m,), r.dtype)
    y = jax.random.normal(jax.random.PRNGKey(1), (n_cells,), r.dtype)

    def repeat(f, v):  # REPEATS applications, each feeding the next (nothing hoisted)
        return jit(lambda v: lax.fori_loop(0, REPEATS, lambda i, w: f(w) * 1e-3 + v, v))

    transposed = lambda z: jax.ops.segment_sum((space.coupling * z[:m]).ravel(), space.cells.ravel(), n_cells)
    fns = {"product A x": (repeat(lambda v: ppe.matvec(system, v), x), x),
           "preconditioner": (repeat(ppe.preconditioner(system, grid.size, space), x), x),
           "of it: (A P)^T z": (jit(lambda v: lax.fori_loop(0, REPEATS, lambda i, w: w + transposed(v + w[0])[0], v)), x),
           "of it: coarse solve": (repeat(lambda v: ppe.coarse_solve(space.inverse, space.lower, v), y), y)}
    medians = timing.paired({k: (lambda f=f, a=a: f(a)) for k, (f, a) in fns.items()}, 9)
    return {k: v / REPEATS * 1e9 / m for k, v in medians.items()}, grid.size


def warm_in_turn(calls: dict, rounds: int) -> dict:
    """Median seconds of each call, the calls in turn, each timed right after an untimed call of itself."""
    times = {k: [] for k in calls}
    for _ in range(rounds):
        for k, call in calls.items():
            jax.block_until_ready(call())
            t0 = time.perf_counter()
            jax.block_until_ready(call())
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def measure(l0: float):
    solver = Solver()
    scene = sc.tank((1.0, 0.4), 0.2, l0, packing=solver.fluid_packing(2))
    model = make_model(scene, Fluid(), solver, 0.1 * l0)
    sim = Simulation(model, 40)
    state = sim.run(n_steps=40).state
    neighbors = sim.model.neighbors.allocate(state.position)
    physics = of_model(model)
    # compiled once: the op names are read off the same executable that is timed and profiled
    step = jit(lambda st, nb: sim.step_fn(st, nb, physics)).lower(state, neighbors).compile()
    names = op_names(step.as_text())
    call = lambda: step(state, neighbors)[0].position
    diag = step(state, neighbors)[2]
    wall = timing.timed(call, 7)[0]
    per_op = profile(call, (), 10)
    stages = collections.Counter()
    for op, us in per_op.items():
        stages[stage_of(names.get(op, ""))] += us
    parts, cells = solve_parts(model, state, neighbors)
    return dict(l0=l0, particles=scene.n_particles, rows=scene.n_rows, slots=neighbors.laplacian_slots,
                wall=wall, iterations=int(diag.cg_iterations), residual=float(diag.cg_residual), cells=cells,
                stages={k: v * 1e3 / scene.n_rows for k, v in stages.items()}, parts=parts, call=call)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--l0s", nargs="+", default=["0.01", "1/150", "1/275", "1/450", "1/700"], metavar="L",
                    help="tank spacings, m (fractions allowed)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "step_stages.md"))
    args = ap.parse_args()
    rows = []
    for text in args.l0s:
        rows.append(measure(float(Fraction(text))))
        print({k: v for k, v in rows[-1].items() if k != "call"}, flush=True)
    # the sizes' steps in turn, one size after another in each round: each tank's figure above is
    # timed in its own minute, and this machine's load moves absolute times by up to 2x between
    # minutes. Each timed call follows an untimed one of the same size, so that a small tank's
    # arrays are in cache as they are in its own run, not evicted by the larger tank before it.
    in_turn = warm_in_turn({r["particles"]: r["call"] for r in rows}, 9)
    for r in rows:
        r["in_turn"] = in_turn[r["particles"]] * 1e6 / r["particles"]
    first = rows[0]
    order = ["CG loop", *[s for s in STAGES if s != "pressure_solve"], "pressure_solve", "other"]
    lines = [
        "# Where the cost per particle grows: the step's stages per row (2D still-water tanks, CPU)",
        "",
        f"Made by `.venv/bin/python benchmarks/step_stages.py --l0s {' '.join(args.l0s)}` on {platform.machine()}, "
        f"{jax.default_backend()}, jax {jax.__version__}, Python {platform.python_version()}; 2 cores, float32, "
        "default solver. `step us/particle`: the step's median wall time over its particles, each tank timed "
        "in its own minute; `in turn`: the same steps in turn, one size after another in each of 9 rounds, each "
        "timed call right after an untimed one of the same size (its arrays in cache as in its own run), so "
        "that every size sees the same load; the stage columns: "
        "XLA's profile of 10 steps, each op's time summed per step and assigned to the step's named scope "
        "(jaxmps/step.py), in ns per pressure row (fluid and wall particles); `CG loop` is the solve's "
        "iterations, `per iteration` that over the CG iterations. Op sums can exceed wall time (XLA runs some "
        "ops on both cores at once). One run, each tank in turn.",
        "",
        "| particles (rows) | slots | step us/particle | ratio | in turn: us/particle | ratio | CG its | cells | "
        + " | ".join(order) + " | CG per iteration |",
        "|---|---|---|---|---|---|---|---|" + "---|" * len(order) + "---|",
    ]
    for r in rows:
        us = r["wall"] * 1e6 / r["particles"]
        lines.append(f"| {r['particles']:,} ({r['rows']:,}) | {r['slots']} | {us:.2f} | "
                     f"{us / (first['wall'] * 1e6 / first['particles']):.2f} | {r['in_turn']:.2f} | "
                     f"{r['in_turn'] / first['in_turn']:.2f} | {r['iterations']} | {r['cells']:,} | "
                     + " | ".join(f"{r['stages'].get(s, 0.0):.0f}" for s in order)
                     + f" | {r['stages'].get('CG loop', 0.0) / max(r['iterations'], 1):.0f} |")
    lines += ["", "## The pressure solve's parts alone (ns per row, one application)", "",
              "| particles | " + " | ".join(first["parts"]) + " |", "|---|" + "---|" * len(first["parts"])]
    for r in rows:
        lines.append(f"| {r['particles']:,} | " + " | ".join(f"{v:.1f}" for v in r["parts"].values()) + " |")
    mb = lambda r: r["rows"] * r["slots"] * 8 / 1e6
    lines += ["", "A product streams the system's (rows, slots) weights and neighbour indices, 8 bytes a slot "
              f"(float32 and int32): by their sizes {mb(first):.1f} MB at {first['rows']:,} rows and "
              f"{mb(rows[-1]):.0f} MB at {rows[-1]['rows']:,} rows, against this machine's 1 MB of L2 a core "
              "and 32 MB of L3 shared (lscpu; a virtual machine's L3 is shared with its host's other guests)."]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
