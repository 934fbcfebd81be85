"""What each pressure-solver choice costs and saves, measured in one run: the record of the speed targets'
"make the step faster" changes.

    .venv/bin/python benchmarks/solver_speed.py [--quick]

Scenes: the still-water tank (1.0 m wide, 0.2 m deep) in 2D at about 5,000 particles
(l0 = 1/150 m) and about 16,000 (l0 = 1/270 m), with dt = 0.1 l0 / (m/s) as in the other
benchmarks. Each scene first settles 40 steps with the default solver; every variant then times
one full step from that same state (its neighbour list allocated afresh), median of repeats after
warm-up with block_until_ready, compile time apart. Variants: preconditioner (Jacobi, two-level),
CG tolerance (1e-5, the default, 1e-6, 1e-8), precision (float32, float64) and, for float32, the
residual precision (`solver.pressure.residual_precision = "float64"`: float32 CG passes correcting a float64
residual, mixed-precision refinement). A variant whose solve does not reach its tolerance says so
(float32 has a floor: the float32 rounding of the exact solution itself has a relative residual of
2.3e-6 at 4,772 unknowns, benchmarks/float32_floor.py). The first refined variant switches jax to 64-bit for the rest of the
process; the plain float32 step is timed again after it, since that switch alone may cost.
Writes benchmarks/results/solver_speed.md.
"""
from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).parent))
from timing import timed  # noqa: E402

from jaxmps import scene as sc  # noqa: E402
from jaxmps.params import of_model  # noqa: E402
from jaxmps.compile import jit  # noqa: E402
from jaxmps.config import Solver
from jaxmps.params import Fluid  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402
from jaxmps.step import make_model  # noqa: E402

VARIANTS = [  # (label, Solver fields); the float64 residual and float64 come last: they switch jax
    # to 64-bit for the process, and the float32 step is timed again after that switch
    ("Jacobi, f32, 1e-5", dict(preconditioner="jacobi")),
    ("two-level, f32, 1e-5", dict(preconditioner="two-level")),
    ("Jacobi, f32, 1e-6", dict(preconditioner="jacobi", cg_tol=1e-6)),
    ("two-level, f32, 1e-6", dict(preconditioner="two-level", cg_tol=1e-6)),
    ("two-level, f32 + f64 residual, 1e-6", dict(preconditioner="two-level", cg_tol=1e-6, residual_precision="float64")),
    ("two-level, f32, 1e-5, after the switch to 64-bit", dict(preconditioner="two-level")),
    ("Jacobi, f32 + f64 residual, 1e-6", dict(preconditioner="jacobi", cg_tol=1e-6, residual_precision="float64")),
    ("two-level, f32 + f64 residual, 1e-5", dict(preconditioner="two-level", residual_precision="float64")),
    ("two-level, f32 + f64 residual, 1e-8", dict(preconditioner="two-level", cg_tol=1e-8, residual_precision="float64")),
    ("Jacobi, f64, 1e-6", dict(preconditioner="jacobi", cg_tol=1e-6, precision="float64")),
    ("two-level, f64, 1e-6", dict(preconditioner="two-level", cg_tol=1e-6, precision="float64")),
]


def settled(scene, dt):
    model = make_model(scene, Fluid(), Solver(), dt)
    r = Simulation(model, 40).run(n_steps=40)
    if not r.ok:
        raise SystemExit(f"{scene.name}: settling failed: {r.message}")
    return r.state


def measure(scene, dt, state, fields, repeats):
    solver = Solver().replace(**fields)
    model = make_model(scene, Fluid(), solver, dt)
    sim = Simulation(model, 1)
    dtype = solver.dtype
    st = jax.tree_util.tree_map(lambda a: a.astype(dtype) if jnp.issubdtype(a.dtype, jnp.floating) else a, state)
    nbrs = sim.model.neighbors.allocate(st.position)
    phys = of_model(model)
    step = jit(lambda s, nb: sim.step_fn(s, nb, phys))
    seconds, compile_s = timed(lambda: step(st, nbrs)[0].position, repeats)
    _, _, diag = step(st, nbrs)
    return dict(ms=seconds * 1e3, compile=compile_s, iters=int(diag.cg_iterations),
                residual=float(diag.cg_residual), reached=float(diag.cg_residual) <= solver.pressure.cg_tol)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="only the 5,000-particle scene")
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "solver_speed.md"))
    args = ap.parse_args()
    sizes = [150, 270][: 1 if args.quick else 2]
    results = {}
    scenes = {}
    for k in sizes:
        l0 = 1.0 / k
        scene = sc.tank((1.0, 0.4), 0.2, l0, name=f"tank-1/{k}")
        scenes[k] = (scene, 0.1 * l0, settled(scene, 0.1 * l0))
    for label, fields in VARIANTS:  # variant-major: float64 comes last for every scene
        for k in sizes:
            scene, dt, state = scenes[k]
            res = measure(scene, dt, state, fields, args.repeats)
            results[(label, k)] = res
            print(label, scene.n_particles, res, flush=True)
    lines = [
        "# Pressure-solver choices: cost of one step (still-water tank, CPU)",
        "",
        f"Made by `.venv/bin/python benchmarks/solver_speed.py` on {platform.processor() or platform.machine()}, "
        f"{jax.devices()[0].device_kind}, jax {jax.__version__}, Python {sys.version.split()[0]}; "
        f"{jax.device_count()} device, {len(__import__('os').sched_getaffinity(0))} cores.",
        "One full step (neighbour update, operators, pressure solve, correction) from a state settled 40 steps,",
        f"median of {args.repeats} after warm-up (block_until_ready); compile time apart. Ratios are to the",
        "Jacobi, float32, 1e-5 row of the same scene, measured in the same run. `residual` is the true relative",
        "residual ||b - A p|| / ||b|| of that step's solve (with the float64 residual: of the float64 solution,",
        "whose float32 rounding the step uses); `no` means the tolerance was not reached (the run would stop",
        "with the pressure-solve cause).",
        "",
        "| scene | particles | variant | step ms | ratio | compile s | CG iterations | residual | reached |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for k in sizes:
        scene = scenes[k][0]
        base = results[(VARIANTS[0][0], k)]["ms"]
        for label, _ in VARIANTS:
            r = results[(label, k)]
            lines.append(f"| 2D l0 = 1/{k} m | {scene.n_particles} | {label} | {r['ms']:.1f} | {r['ms'] / base:.2f} | "
                         f"{r['compile']:.1f} | {r['iters']} | {r['residual']:.1e} | {'yes' if r['reached'] else 'no'} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
