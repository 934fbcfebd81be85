"""Cost of one MPS step, split into neighbour update, operators and pressure solve.

    .venv/bin/python benchmarks/step_cost.py [--quick] [--large] [--set 'solver.pressure.preconditioner="jacobi"']

Scenes: the still-water tank (1.0 m wide, 0.2 m deep) in 2D at l0 = 0.02, 0.01, 0.005, 0.0025 m
(and 0.00125 m, 130,000 particles, with --large) and a 3D tank (0.2 m x 0.2 m base, 0.1 m deep)
at l0 = 0.02, 0.0125, 0.01 m (and 1/120 m with --large), packed as the solver's scheme packs its fluid
(the default stable scheme: hexagonal in 2D), each advanced 40 steps from the lattice
first (so the pressure solve sees a settling state, not the trivial first step). Every figure is
a median over repeats after warm-up, with block_until_ready; compile time is the first call minus
one run, with the persistent compilation cache off; memory is XLA's analysis of the compiled step (arguments, outputs and temporaries),
which says how far N can grow on this machine. Writes benchmarks/results/step_cost.md (or --out).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

# compile times here are compiles, not reads of jaxmps's persistent compilation cache
os.environ["JAXMPS_CACHE_DIR"] = "off"

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).parent))
import timing  # noqa: E402

from jaxmps import casefile, cases  # noqa: E402
from jaxmps.coarse_grid import coarse_grid_for  # noqa: E402
from jaxmps.params import of_model  # noqa: E402
from jaxmps import operators as ops  # noqa: E402
from jaxmps import pressure as ppe  # noqa: E402
from jaxmps import scene as sc  # noqa: E402
from jaxmps.compile import jit  # noqa: E402
from jaxmps.config import Solver
from jaxmps.params import Fluid  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402
from jaxmps.step import make_model  # noqa: E402
from jaxmps.surface import free_surface  # noqa: E402


def timed(fn, *args, repeats=10):
    seconds, compile_s = timing.timed(lambda: fn(*args), repeats)
    return seconds * 1e3, compile_s


def measure(label, scene, dt, repeats, solver=Solver()):
    model = make_model(scene, Fluid(), solver, dt)
    sim = Simulation(model, 40)
    r = sim.run(n_steps=40)
    # a settling run that stops (float32 cannot reach the tolerance on the largest systems) is
    # timed from its last good state and says so
    settle_note = "" if r.ok else r.message.split(";")[0]
    state = r.state
    # a list built at these positions: the timed step is one between rebuilds (what a step costs
    # most of the time; the rebuild, and what the step forms at it, is the `rebuild` column and
    # benchmarks/step_against.py --case)
    nbrs = sim.model.neighbors.allocate(state.position)
    b = sim.model.neighbors
    phys = of_model(model)
    l0, D = scene.l0, scene.dimension
    re_d, re_l = solver.operators.re_density * l0, solver.operators.re_laplacian * l0
    m, nf = scene.n_rows, scene.n_fluid
    dref, lref = model.density_ref, model.laplacian_ref

    def one_step(st, nb):
        return sim.step_fn(st, nb, phys)[0].position

    ynn = solver.compile.cpu_ynn_fusions  # compiled as Simulation compiles them
    step = jit(one_step, ynn_fusions=ynn)
    _, step_compile = timed(step, state, nbrs, repeats=1)
    mem = step.lower(state, nbrs).compile().memory_analysis()
    mem_mb = float("nan") if mem is None else (mem.argument_size_in_bytes + mem.output_size_in_bytes +
                                                mem.temp_size_in_bytes) / 2**20

    # A/Bs timed in turn with the step itself: the same step reading all K slots at the Laplacian
    # radius (before the Laplacian slots), the same step reading every slot at both radii (the
    # layout before the ordered rows of neighbors.py), and the same step compiled by plain jax.jit
    # with XLA's default options (before jaxmps/compile.py)
    k = int(nbrs.idx.shape[1])
    whole = nbrs.set(laplacian_slots=k) if hasattr(nbrs, "window") else nbrs  # only the sorted build's list has them
    every = whole.set(density_slots=k)
    plain = jax.jit(one_step)
    medians = timing.paired({"step": lambda: step(state, nbrs), "every": lambda: step(state, every),
                             "whole": lambda: step(state, whole), "xla": lambda: plain(state, nbrs)}, repeats)
    step_ms, every_ms, whole_ms, xla_ms = (medians[k] * 1e3 for k in ("step", "every", "whole", "xla"))

    update = jit(lambda r, nb: b.update(r, nb).idx, ynn_fusions=ynn)
    update_ms, _ = timed(update, state.position, nbrs, repeats=repeats)
    # a reference far from every particle makes the update rebuild (and order the new rows)
    shifted = nbrs.set(reference_position=nbrs.reference_position + 1e3)
    rebuild_ms, _ = timed(update, state.position, shifted, repeats=max(3, repeats // 3))

    def operators(r, u, nb):
        # as step.py: the density-radius operators on the density slots, corrected as configured
        pr = ops.pairs(r, nb.idx[:m], l0, re_d, re_l, solver.operators.kernel)
        pd = ops.pairs(r, nb.idx[:m, :nb.density_slots], l0, re_d, re_l, solver.operators.kernel)
        n = ops.number_density(pd.w_density)
        surf = free_surface(n / dref.n0, ops.surface_asymmetry(pd, dref, D), True, solver, dref.surface_asymmetry)
        corr = None
        if solver.operators.gradient == "corrected":
            corr = ops.corrective_inverse(ops.correction_matrix(pd, dref, D), solver.operators.correction_det_low,
                                          solver.operators.correction_det_high)
            corr = jnp.concatenate([corr, jnp.broadcast_to(jnp.eye(D, dtype=r.dtype), (r.shape[0] - m, D, D))])
        div = ops.divergence(u, pd, dref, D, corr)
        g = ops.gradient(jnp.ones(r.shape[0], r.dtype), ops.rows(pd, nf), dref, D, corr)
        pn = ops.pairs(r, nb.idx[:nf], l0, re_d, re_l, solver.operators.kernel)
        lap = ops.laplacian(u, pn, lref, D)
        return n, surf, div, g, lap, pr, ops.number_density(pr.w_laplacian)

    op_fn = jit(lambda r, u, nb: operators(r, u, nb)[:5], ynn_fusions=ynn)
    ops_ms, _ = timed(op_fn, state.position, state.velocity, nbrs, repeats=repeats)

    n, surf, div, _, _, pr, n_lap = jit(operators, ynn_fusions=ynn)(state.position, state.velocity, nbrs)
    pl = ops.columns(pr, nbrs.laplacian_slots)  # the slots the step solves on (the list keeps every coupling there)
    system = ppe.assemble(pl.index, pl.w_laplacian, surf, n_lap, lref.n0)
    rho, gamma = model.fluid.density, solver.method.gamma
    p_ref = rho * l0**2 / dt**2
    src = (1 - gamma) * rho / dt * div - gamma * rho / dt**2 * jnp.where(surf, 0.0, (n - dref.n0) / dref.n0)
    rhs = -src / (2 * D / (lref.n0 * lref.lam)) / p_ref  # as in step.py
    coarse = coarse_grid_for(scene, solver)  # as step.py chooses it
    if coarse is not None:
        system = system._replace(aggregate=coarse.aggregate(state.position[:m]))
    n_agg = 0 if coarse is None else coarse.size
    # with the coarse space the settled state carries, as the step between rebuilds solves
    solve = jit(lambda b, x0: ppe.solve(system, b, x0, solver.pressure.cg_tol, solver.pressure.cg_maxiter, n_agg, None, state.coarse),
                ynn_fusions=ynn)
    x0 = state.pressure[:m] / p_ref
    solve_ms, _ = timed(solve, rhs, x0, repeats=repeats)
    _, info = solve(rhs, x0)
    return dict(label=label, N=scene.n_particles, fluid=nf, rows=m, K=int(nbrs.idx.shape[1]),
                slots=int(nbrs.density_slots), lap_slots=int(nbrs.laplacian_slots), whole=whole_ms, every=every_ms, xla=xla_ms, step=step_ms, compile=step_compile, update=update_ms, rebuild=rebuild_ms, ops=ops_ms,
                solve=solve_ms, iters=int(info.iterations), residual=float(info.residual), memory=mem_mb,
                coarse=n_agg, note=settle_note)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="only the two smallest scenes")
    ap.add_argument("--large", action="store_true", help="add 2D l0 = 0.00125 m and 3D l0 = 1/120 m")
    ap.add_argument("--set", action="append", default=[], metavar="solver.FIELD=VALUE",
                    help="a solver field, as in case files (for example solver.pressure.preconditioner=\"jacobi\")")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "step_cost.md"))
    args = ap.parse_args()
    solver = Solver()
    for item in args.set:
        key, _, value = item.partition("=")
        if not key.startswith("solver."):
            raise SystemExit(f"--set {item!r}: only solver.* fields")
        solver = casefile.apply_sets(cases.Case("bench", solver=solver), [item]).solver
    # each tank packed as the solver's scheme packs it (the stable scheme's 2D fluid is hexagonal)
    def tank2(l0):
        return sc.tank((1.0, 0.4), 0.2, l0, packing=solver.fluid_packing(2))

    def tank3(l0):
        return sc.tank((0.2, 0.2, 0.2), 0.1, l0, packing=solver.fluid_packing(3))

    scenes = [("2D l0=0.02", tank2(0.02), 2e-3),
              ("2D l0=0.01", tank2(0.01), 1e-3),
              ("2D l0=0.00625", tank2(0.00625), 6.25e-4),
              ("2D l0=0.005", tank2(0.005), 5e-4),
              ("2D l0=1/275", tank2(1 / 275), 1 / 2750),
              ("2D l0=0.0025", tank2(0.0025), 2.5e-4),
              ("3D l0=0.02", tank3(0.02), 2e-3),
              ("3D l0=0.0125", tank3(0.0125), 1.25e-3),
              ("3D l0=0.01", tank3(0.01), 1e-3)]
    if args.large:
        scenes.insert(6, ("2D l0=0.00125", tank2(0.00125), 1.25e-4))  # after 0.0025 m
        scenes.append(("3D l0=1/120", tank3(1 / 120), 1 / 1200))
    if args.quick:
        scenes = [scenes[0], next(s for s in scenes if s[0].startswith("3D"))]
    rows = []
    for label, scene, dt in scenes:
        res = measure(label, scene, dt, repeats=10 if scene.n_particles < 50_000 else 3, solver=solver)
        rows.append(res)
        print(res, flush=True)
    changed = ", ".join(args.set) or "defaults"
    lines = [
        f"# Step cost (still-water tank, float32, CPU; solver: {changed})",
        "",
        f"Made by `.venv/bin/python benchmarks/step_cost.py{' --large' if args.large else ''}"
        f"{''.join(f' --set {x}' for x in args.set)}` on {platform.processor() or platform.machine()}, "
        f"{jax.devices()[0].device_kind}, jax {jax.__version__}, Python {sys.version.split()[0]}.",
        "Each tank is settled 40 steps and its step timed from there with a list built at those positions, so",
        "the step timed is one between rebuilds (the two-level solve's coarse space is then the one the state",
        "carries: `step.State.coarse`; a whole flowing run, rebuilds included, is benchmarks/step_against.py --case).",
        "Medians of 10 runs (3 above 50,000 particles) after warm-up (block_until_ready); compile time is the first",
        "call minus one run (the persistent compilation cache off). `update` is the neighbour update (the default sorted cell-list build) without a rebuild, `rebuild` with one;",
        "`operators` is the pair geometry at both radii, number density, surface detection, the corrective",
        "matrix, divergence, gradient and the viscous Laplacian; `K` is the neighbour capacity (pair slots per row)",
        "and `slots` the leading slots the density-radius operators read (neighbors.py orders each row at a",
        "rebuild); `all slots ms` is the same step reading all K slots at both radii (the layout",
        "before the ordered rows), and `XLA defaults ms` the same step compiled by plain jax.jit (XLA's YNNPACK",
        "fusions on, which jaxmps turns off unless `solver.compile.cpu_ynn_fusions`), both timed in turn with the step",
        "(one call of each per round, medians); `lap slots` are the leading slots the viscous term and the",
        "pressure equation read (cell_list.py orders rows by distance and rebuilds before a pair beyond them",
        "comes within the Laplacian radius), and `all-slot solve ms` the same step on all K there (the step",
        "before the Laplacian slots), timed in turn with it too;",
        "`solve` is the pressure solve from the previous pressure (tol "
        f"{solver.pressure.cg_tol:g}, preconditioner {solver.pressure.preconditioner!r}; `coarse`: cells of the two-level one, 0: Jacobi,",
        "with the state's coarse space; the system assembled with the flag closure, not the stable scheme's ramp);",
        "`us/particle-step` is the step time over all particles (fluid, wall and ghost); `memory` is XLA's",
        "analysis of the compiled step (arguments + outputs + temporaries).",
        "",
        "| scene | particles (fluid / rows) | K | slots | lap slots | step ms | all-slot solve ms | all slots ms | XLA defaults ms | us/particle-step | "
        "compile s | update ms | rebuild ms | operators ms | solve ms | CG iters | residual | coarse | memory MB |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['label']} | {r['N']} ({r['fluid']} / {r['rows']}) | {r['K']} | {r['slots']} | "
                     f"{r['lap_slots']} | {r['step']:.1f} | {r['whole']:.1f} | {r['every']:.1f} | {r['xla']:.1f} | "
                     f"{1e3 * r['step'] / r['N']:.2f} | {r['compile']:.1f} | {r['update']:.2f} | {r['rebuild']:.1f} | "
                     f"{r['ops']:.1f} | {r['solve']:.1f} | {r['iters']} | {r['residual']:.1e} | {r['coarse']} | "
                     f"{r['memory']:.0f} |")
    notes = [f"- {r['label']}: the 40 settling steps stopped early ({r['note']}); timed from the last good state."
             for r in rows if r["note"]]
    if notes:
        lines += [""] + notes
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
