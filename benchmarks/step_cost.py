"""Cost of one MPS step, split into neighbour update, operators and pressure solve.

    .venv/bin/python benchmarks/step_cost.py [--quick]

Scenes: the still-water tank (1.0 m wide, 0.2 m deep) in 2D at l0 = 0.02, 0.01, 0.005 m and a
3D tank (0.2 m x 0.2 m base, 0.1 m deep) at l0 = 0.02 and 0.0125 m, each advanced 40 steps from
the lattice first (so the pressure solve sees a settling state, not the trivial first step).
Every figure is a median over repeats after warm-up, with block_until_ready; compile time is
the first call minus one run. Writes benchmarks/results/step_cost.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from jaxmps import operators as ops
from jaxmps import pressure as ppe
from jaxmps import scene as sc
from jaxmps.config import Fluid, Solver
from jaxmps.simulate import Simulation
from jaxmps.step import make_model
from jaxmps.surface import free_surface


def timed(fn, *args, repeats=10):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        runs.append(time.perf_counter() - t0)
    med = statistics.median(runs)
    return med * 1e3, max(first - med, 0.0)


def measure(label, scene, dt, repeats):
    solver = Solver()
    model = make_model(scene, Fluid(), solver, dt)
    sim = Simulation(model, 40)
    r = sim.run(n_steps=40)
    assert r.ok, r.message
    state, nbrs = r.state, r.neighbors
    b = sim.builder
    phys = model.physics()
    l0, D = scene.l0, scene.dimension
    re_d, re_l = solver.re_density * l0, solver.re_laplacian * l0
    m, nf = scene.n_rows, scene.n_fluid
    dref, lref = model.density_ref, model.laplacian_ref

    step = jax.jit(lambda st, nb: sim.step_fn(st, nb, phys)[0].position)
    step_ms, step_compile = timed(step, state, nbrs, repeats=repeats)

    update = jax.jit(lambda r, nb: b.update(r, nb).idx)
    update_ms, _ = timed(update, state.position, nbrs, repeats=repeats)
    # a reference far from every particle makes the update rebuild
    shifted = dataclasses.replace(nbrs, reference_position=nbrs.reference_position + 1e3)
    rebuild_ms, _ = timed(update, state.position, shifted, repeats=max(3, repeats // 3))

    def operators(r, u, idx):
        pr = ops.pairs(r, idx[:m], l0, re_d, re_l, solver.kernel)
        n = ops.number_density(pr.w_density)
        surf = free_surface(n / dref.n0, ops.surface_asymmetry(pr, dref, D), True, solver, dref.surface_asymmetry)
        div = ops.divergence(u, pr, dref, D)
        g = ops.gradient(jnp.ones(r.shape[0], r.dtype), ops.rows(pr, nf), dref, D)
        pn = ops.pairs(r, idx[:nf], l0, re_d, re_l, solver.kernel)
        lap = ops.laplacian(u, pn, lref, D)
        return n, surf, div, g, lap, pr, ops.number_density(pr.w_laplacian)

    op_fn = jax.jit(lambda r, u, idx: operators(r, u, idx)[:5])
    ops_ms, _ = timed(op_fn, state.position, state.velocity, nbrs.idx, repeats=repeats)

    n, surf, div, _, _, pr, n_lap = jax.jit(operators)(state.position, state.velocity, nbrs.idx)
    system = ppe.assemble(pr.index, pr.w_laplacian, surf, n_lap, lref.n0)
    rho, gamma = model.fluid.density, solver.gamma
    p_ref = rho * l0**2 / dt**2
    src = (1 - gamma) * rho / dt * div - gamma * rho / dt**2 * jnp.where(surf, 0.0, (n - dref.n0) / dref.n0)
    rhs = -src / (2 * D / (lref.n0 * lref.lam)) / p_ref  # as in step.py
    solve = jax.jit(lambda b, x0: ppe.solve(system, b, x0, solver.cg_tol, solver.cg_maxiter))
    x0 = state.pressure[:m] / p_ref
    solve_ms, _ = timed(solve, rhs, x0, repeats=repeats)
    _, info = solve(rhs, x0)
    return dict(label=label, N=scene.n_particles, fluid=nf, rows=m, K=int(nbrs.idx.shape[1]),
                step=step_ms, compile=step_compile, update=update_ms, rebuild=rebuild_ms, ops=ops_ms,
                solve=solve_ms, iters=int(info.iterations), residual=float(info.residual))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="only the two smallest scenes")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "step_cost.md"))
    args = ap.parse_args()
    scenes = [("2D l0=0.02", sc.tank((1.0, 0.4), 0.2, 0.02), 2e-3),
              ("2D l0=0.01", sc.tank((1.0, 0.4), 0.2, 0.01), 1e-3),
              ("2D l0=0.005", sc.tank((1.0, 0.4), 0.2, 0.005), 5e-4),
              ("3D l0=0.02", sc.tank((0.2, 0.2, 0.2), 0.1, 0.02), 2e-3),
              ("3D l0=0.0125", sc.tank((0.2, 0.2, 0.2), 0.1, 0.0125), 1.25e-3)]
    if args.quick:
        scenes = [scenes[0], scenes[3]]
    rows = []
    for label, scene, dt in scenes:
        res = measure(label, scene, dt, repeats=10)
        rows.append(res)
        print(res, flush=True)
    lines = [
        "# Step cost (still-water tank, float32, CPU)",
        "",
        f"Made by `.venv/bin/python benchmarks/step_cost.py` on {platform.processor() or platform.machine()}, "
        f"{jax.devices()[0].device_kind}, jax {jax.__version__}, Python {sys.version.split()[0]}.",
        "Medians of 10 runs after warm-up (block_until_ready); compile time is the first call minus one run.",
        "`update` is the jax-md neighbour update without a rebuild, `rebuild` with one; `operators` is the",
        "pair geometry at both radii, number density, surface detection, divergence, gradient and the viscous",
        "Laplacian; `solve` is the Jacobi-PCG pressure solve from the previous pressure (tol 1e-5).",
        "",
        "| scene | particles (fluid / rows) | K | step ms | compile s | update ms | rebuild ms | operators ms | solve ms | CG iters | residual |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['label']} | {r['N']} ({r['fluid']} / {r['rows']}) | {r['K']} | {r['step']:.1f} | "
                     f"{r['compile']:.1f} | {r['update']:.2f} | {r['rebuild']:.1f} | {r['ops']:.1f} | "
                     f"{r['solve']:.1f} | {r['iters']} | {r['residual']:.1e} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
