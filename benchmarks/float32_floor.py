"""How far a float32 pressure solve can go: its residual floor, and what refinement reaches.

    .venv/bin/python benchmarks/float32_floor.py

Scenes: the still-water tank (1.0 m wide, 0.2 m deep) in 2D at l0 = 1/50, 1/100, 1/150 and
1/270 m (dt = 0.1 l0 / (m/s), as solver_speed.py), settled 40 steps in float32. At that state
the next step's pressure system (float32, as step.py assembles it, Jacobi; its explicit part without
the viscous term) is solved in float64 to
1e-13 (the exact solution of the float32 system) and rounded to float32: the float64 residual of
that rounding is the floor no float32 solution can go below. Then the float32 solve at cg_tol
1e-5, 1e-6, 1e-8 and the refined one (`residual_precision = "float64"`) at 1e-6, 1e-8, from the
previous pressure: the residual each reports, whether it reached its tolerance, and its
relative error against the exact solution. About 1 min. Writes benchmarks/results/float32_floor.md.
"""
from __future__ import annotations

import argparse
import platform
from pathlib import Path

import jax
import jax.numpy as jnp

from jaxmps import operators as ops
from jaxmps.params import of_model  # noqa: E402
from jaxmps import pressure as ppe
from jaxmps import scene as sc
from jaxmps.compile import jit
from jaxmps.config import Solver
from jaxmps.params import Fluid
from jaxmps.simulation import Simulation
from jaxmps.step import make_model
from jaxmps.surface import free_surface

SIZES = (50, 100, 150, 270)
SOLVES = [("float32", 1e-5, None), ("float32", 1e-6, None), ("float32", 1e-8, None),
          ("float32 + float64 residual", 1e-6, jnp.float64), ("float32 + float64 residual", 1e-8, jnp.float64)]


def system_at(k):
    l0 = 1.0 / k
    scene = sc.tank((1.0, 0.4), 0.2, l0, name=f"tank-1/{k}")
    solver = Solver().replace(preconditioner="jacobi")
    model = make_model(scene, Fluid(), solver, 0.1 * l0)
    sim = Simulation(model, 40)
    r = sim.run(n_steps=40)
    state, nb = r.state, r.neighbors
    m, D, dt = scene.n_rows, scene.dimension, model.dt
    dref, lref = model.density_ref, model.laplacian_ref
    # the pressure system of the next step at this state, as step.py assembles it (its explicit part
    # without the viscous term, which is 1e-6 of gravity's here)
    nf = scene.n_fluid
    g = of_model(model).gravity
    u_star = state.velocity.at[:nf].add(dt * g)
    r_star = state.position + dt * u_star
    nb = sim.model.neighbors.update(r_star, nb)
    pr = ops.pairs(r_star, nb.idx[:m], l0, solver.operators.re_density * l0, solver.operators.re_laplacian * l0, solver.operators.kernel)
    pd = ops.columns(pr, nb.density_slots)
    n = ops.number_density(pd.w_density)
    surf = free_surface(n / dref.n0, ops.surface_asymmetry(pd, dref, D), True, solver, dref.surface_asymmetry)
    corr = ops.corrective_inverse(ops.correction_matrix(pd, dref, D), solver.operators.correction_det_low,
                                  solver.operators.correction_det_high)
    corr = jnp.concatenate([corr, jnp.broadcast_to(jnp.eye(D, dtype=corr.dtype), (scene.n_particles - m, D, D))])
    div = ops.divergence(u_star, pd, dref, D, corr)
    rho, gamma = model.fluid.density, solver.method.gamma
    src = (1 - gamma) * rho / dt * div - gamma * rho / dt**2 * jnp.where(surf, 0.0, (n - dref.n0) / dref.n0)
    p_ref = rho * l0**2 / dt**2
    b = -src / (2 * D / (lref.n0 * lref.lam)) / p_ref
    system = ppe.assemble(pr.index, pr.w_laplacian, surf, ops.number_density(pr.w_laplacian), lref.n0)
    return scene, system, b, state.pressure[:m] / p_ref, r.ok


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "float32_floor.md"))
    args = ap.parse_args()
    rows = []
    for k in SIZES:
        jax.config.update("jax_enable_x64", False)  # the float32 state as a float32 run has it
        scene, system, b, x0, ok = system_at(k)
        jax.config.update("jax_enable_x64", True)
        exact_system = system._replace(weight=system.weight.astype(jnp.float64), virtual=system.virtual.astype(jnp.float64))
        b64 = b.astype(jnp.float64)
        exact, info = ppe.solve(exact_system, b64, x0.astype(jnp.float64), 1e-13, 20000)
        assert float(info.residual) <= 1e-13, float(info.residual)

        def residual(x):
            return float(jnp.linalg.norm(b64 - ppe.matvec(exact_system, x.astype(jnp.float64))) / jnp.linalg.norm(b64))

        def error(x):
            return float(jnp.linalg.norm(x.astype(jnp.float64) - exact) / jnp.linalg.norm(exact))

        floor = residual(exact.astype(jnp.float32))
        cells = [f"1/{k}", str(system.virtual.shape[0]), f"{floor:.1e}", f"{error(exact.astype(jnp.float32)):.1e}"]
        for _, tol, acc in SOLVES:
            x, inf = jit(lambda b, x0: ppe.solve(system, b, x0, tol, 5000, 0, acc))(b, x0)
            cells.append(f"{float(inf.residual):.1e} ({'yes' if float(inf.residual) <= tol else 'no'}, "
                         f"{int(inf.iterations)}) / {error(x):.1e}")
        rows.append("| " + " | ".join(cells) + " |")
        print(rows[-1], "" if ok else "(settling stopped early)", flush=True)
    head = " | ".join(f"{label}, {tol:g}" for label, tol, _ in SOLVES)
    text = "\n".join([
        "# The float32 floor of the pressure solve (still-water tank, 2D, Jacobi)",
        "",
        f"Made by `.venv/bin/python benchmarks/float32_floor.py` on {platform.machine()}, jax {jax.__version__}.",
        "The pressure system of the step after 40 settling steps, float32 as a run assembles it. `floor`: the",
        "float64 relative residual ||b - A x|| / ||b|| of the exact solution (float64 solve to 1e-13) rounded to",
        "float32, which no float32 pressure can beat; `rounding error`: that rounding's relative error. Each solve:",
        "reported residual (reached?, CG iterations) / relative error against the exact solution. The refined",
        "solve reports the residual of its float64 solution; its error is that of the float32 pressure it returns.",
        "",
        f"| l0 m | unknowns | floor | rounding error | {head} |",
        "|---|---|---|---|" + "---|" * len(SOLVES),
        *rows,
        "",
    ])
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
