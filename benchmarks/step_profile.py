"""Where one step's time goes, op by op (XLA's own profile), and what that says about the
step-time floor of this design on this machine: the speed targets against measurement.

    .venv/bin/python benchmarks/step_profile.py [--quick]

Scenes: the still-water tank (1.0 m wide, 0.2 m deep) in 2D at the speed targets' two sizes,
about 5,000 particles (l0 = 1/150 m) and about 16,000 (l0 = 1/270 m), settled 40 steps.
Variants: the default (float32, cg_tol 1e-5) and the targets' tolerance (cg_tol 1e-6, reached
in float32 with the float64 residual, `solver.pressure.residual_precision = "float64"`).

For each: the step's median wall time after warm-up (block_until_ready), then 10 steps under
`jax.profiler.trace`; each XLA op (thunk) of the trace is summed per step and named by its
`op_name` from the compiled HLO. Ops inside the pressure solve's loops (op_name with `while`) are
the CG iterations; their sum over the iteration count is the cost of one iteration, and that
cost times the iterations the tolerance needs is what the solve alone costs. Op sums can exceed
the wall time (XLA runs some ops on both cores at once).

The same step compiled with XLA's default options (plain jax.jit, YNNPACK fusions on) is timed in
turn with the jaxmps one (jaxmps/compile.py), the A/B of that choice.
Also timed in turn, at each scene's coarse-grid size: 32 coarse corrections by two triangular
solves (cho_solve) against one formed inverse and 32 dense products (pressure.py's choice).
Writes benchmarks/results/step_profile.md (or --out).
"""
from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import platform
import re
import shutil
import sys
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import timing  # noqa: E402

from jaxmps import pressure as ppe  # noqa: E402
from jaxmps.coarse_grid import coarse_grid_for  # noqa: E402
from jaxmps.params import of_model  # noqa: E402
from jaxmps import scene as sc  # noqa: E402
from jaxmps.compile import jit  # noqa: E402
from jaxmps.config import Solver
from jaxmps.params import Fluid  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402
from jaxmps.step import make_model  # noqa: E402

SCENES = [("2D l0 = 1/150 m", 1 / 150), ("2D l0 = 1/270 m", 1 / 270)]
VARIANTS = [("f32, 1e-5", dict()), ("f32 + f64 residual, 1e-6", dict(cg_tol=1e-6, residual_precision="float64"))]
TARGET_MS = {0: 10.0, 1: 40.0}  # the speed targets: about 5,000 particles under 10 ms, 16,000 under 40 ms
PROFILED_STEPS = 10


def op_names(compiled_text: str) -> dict:
    """HLO instruction name -> its op_name (what jax op it came from)."""
    names = {}
    for line in compiled_text.splitlines():
        m = re.match(r"\s*(?:ROOT )?%?([\w.\-]+) = .*?op_name=\"([^\"]+)\"", line)
        if m:
            names[m.group(1)] = m.group(2)
    return names


def profile(fn, args, steps: int) -> collections.Counter:
    """Microseconds per step of each XLA op over `steps` calls of fn(*args)."""
    logdir = tempfile.mkdtemp(prefix="jaxmps-profile-")
    try:
        with jax.profiler.trace(logdir, create_perfetto_trace=True):
            for _ in range(steps):
                jax.block_until_ready(fn(*args))
        trace = sorted(glob.glob(f"{logdir}/**/*.trace.json.gz", recursive=True))[-1]
        events = json.load(gzip.open(trace))["traceEvents"]
    finally:
        shutil.rmtree(logdir, ignore_errors=True)
    per_op = collections.Counter()
    for e in events:
        # XLA's ops only: not the Python frames ($...), the executor, the thread pool, or the
        # control-flow ops (while, conditional, cond.N), whose spans hold the ops of their bodies
        if e.get("ph") == "X" and not e["name"].startswith(("$", "Thunk", "Pjit", "Slinky", "Common", "while",
                                                             "conditional", "cond.")):
            per_op[e["name"]] += e.get("dur", 0) / steps
    return per_op


def coarse_apply_ms(nc: int, repeats: int = 20):
    """(32 cho_solves, forming the inverse + 32 products) in ms, on an SPD nc x nc matrix."""
    from jax.scipy.linalg import cho_solve
    rng = np.random.default_rng(0)
    b = rng.random((nc, nc)).astype(np.float32)
    a = jnp.asarray(b @ b.T + nc * np.eye(nc, dtype=np.float32))
    r = jnp.asarray(rng.random(nc).astype(np.float32))
    chol = jnp.linalg.cholesky(a)
    by_solves = jit(lambda c, r: jax.lax.fori_loop(0, 32, lambda i, y: cho_solve((c, True), y) * 1e-3 + r, r))

    def by_inverse(c, r):  # formed as pressure.py forms it: L^-T L^-1 from one triangular solve
        from jax.scipy.linalg import solve_triangular
        l_inverse = solve_triangular(c, jnp.eye(nc, dtype=c.dtype), lower=True)
        inv = l_inverse.T @ l_inverse
        return jax.lax.fori_loop(0, 32, lambda i, y: (inv @ y) * 1e-3 + r, r)

    by_inverse = jit(by_inverse)  # compiled as the step is (jaxmps.compile.jit)
    medians = timing.paired({"solves": lambda: by_solves(chol, r), "inverse": lambda: by_inverse(chol, r)}, repeats)
    return medians["solves"] * 1e3, medians["inverse"] * 1e3


def measure(label, l0, variant, fields, repeats):
    scene = sc.tank((1.0, 0.4), 0.2, l0)
    dt = 0.1 * l0
    settle = Simulation(make_model(scene, Fluid(), Solver(), dt), 40).run(n_steps=40)
    model = make_model(scene, Fluid(), Solver().replace(**fields), dt)
    sim = Simulation(model, 40)
    nbrs = sim.model.neighbors.allocate(settle.state.position)
    phys = of_model(model)
    state = settle.state
    def one_step(st, nb):
        return sim.step_fn(st, nb, phys)

    step = jit(one_step)
    _, compile_s = timing.timed(lambda: step(state, nbrs)[0].position, 1)
    names = op_names(step.lower(state, nbrs).compile().as_text())
    diag = step(state, nbrs)[2]
    # the A/B of compile.py's options: the same function compiled with XLA's defaults (plain
    # jax.jit), timed in turn with the jaxmps one so that both see the same machine load
    plain = jax.jit(one_step)
    medians = timing.paired({"jaxmps": lambda: step(state, nbrs), "xla": lambda: plain(state, nbrs)}, repeats)
    per_op = profile(lambda: step(state, nbrs)[0].position, (), PROFILED_STEPS)
    iters = int(diag.cg_iterations)
    # the CG loop: ops inside its body, or the body compiled as one call (op_name .../while)
    in_loop = {k: v for k, v in per_op.items() if "while" in names.get(k, "")}
    cg_ms = sum(in_loop.values()) / 1e3
    total_ms = sum(per_op.values()) / 1e3
    top = [(k, v / 1e3, names.get(k, "")) for k, v in per_op.most_common(8)]
    coarse = coarse_grid_for(scene, model.solver)
    return dict(label=label, variant=variant, particles=scene.n_particles, rows=scene.n_rows, step=medians["jaxmps"] * 1e3,
                compile=compile_s, iters=iters, residual=float(diag.cg_residual), ops=total_ms, cg=cg_ms,
                per_iter=cg_ms / max(iters, 1), rest=total_ms - cg_ms, top=top,
                coarse=0 if coarse is None else coarse.size, K=int(nbrs.idx.shape[1]), xla=medians["xla"] * 1e3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the smaller scene only")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "step_profile.md"))
    args = ap.parse_args()
    scenes = SCENES[:1] if args.quick else SCENES
    rows = []
    for s, (label, l0) in enumerate(scenes):
        for variant, fields in VARIANTS:
            res = measure(label, l0, variant, fields, repeats=10)
            res["target"] = TARGET_MS[s]
            rows.append(res)
            print({k: v for k, v in res.items() if k != "top"}, flush=True)
    coarse_sizes = sorted({r["coarse"] for r in rows if r["coarse"]})
    coarse = [(nc, *coarse_apply_ms(nc)) for nc in coarse_sizes]

    lines = [
        "# Step profile: where a step's time goes, and the floor it sets (2D still-water tank, CPU)",
        "",
        f"Made by `.venv/bin/python benchmarks/step_profile.py{' --quick' if args.quick else ''}` on "
        f"{platform.machine()}, {jax.default_backend()}, jax {jax.__version__}, Python {platform.python_version()}; "
        f"{jax.local_device_count()} device, 2 cores. `step ms`: median wall time of one step after warm-up "
        f"(block_until_ready), timed in turn with `XLA defaults ms`; `ops ms`: XLA's profile of {PROFILED_STEPS} steps, op times summed per step "
        "(XLA runs some ops on both cores at once, so this can exceed the wall time); `CG loop ms`: the ops "
        "inside the pressure solve's CG loop; `ms / iteration`: that over the CG iterations; `rest ms`: every "
        "other op (neighbour update, pair geometry at both radii, number density, surface detection, "
        "corrective matrix, divergence, assembly, coarse matrix and its Cholesky, gradient, correction). "
        "`XLA defaults ms`: the same step compiled with plain jax.jit, that is with XLA's YNNPACK fusions "
        "(jaxmps/compile.py turns them off), and `ratio` the jaxmps step over it, both timed in turn in this "
        "run (medians of the paired runs). "
        "`target ms`: the speed target for the size (about 5,000 particles: 10 ms; 16,000: 40 ms; "
        "relative residual 1e-6 or tighter).",
        "",
        "| scene | particles (rows) | K | solver | step ms | target ms | XLA defaults ms | ratio | CG iterations | residual | ops ms | CG loop ms | ms / iteration | rest ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['label']} | {r['particles']} ({r['rows']}) | {r['K']} | {r['variant']} | {r['step']:.1f} | "
                     f"{r['target']:.0f} | {r['xla']:.1f} | {r['step'] / r['xla']:.2f} | {r['iters']} | "
                     f"{r['residual']:.1e} | {r['ops']:.1f} | {r['cg']:.1f} | {r['per_iter']:.2f} | {r['rest']:.1f} |")
    lines += ["", "## The floor", ""]
    for r in rows:
        if r["variant"] != VARIANTS[1][0]:
            continue
        lines.append(f"- {r['label']}, at the targets' tolerance: {r['iters']} CG iterations at {r['per_iter']:.2f} ms "
                     f"each are {r['cg']:.1f} ms of CG alone (half as many iterations: {r['cg'] / 2:.1f} ms), "
                     f"against a target of {r['target']:.0f} ms for the whole step; the ops outside the CG loop "
                     f"add {r['rest']:.1f} ms.")
    lines += [
        "",
        "A CG iteration is one matrix-free product (a gather of the pressure at every pair slot, then a",
        "weighted row sum), the preconditioner (Jacobi and the coarse correction) and three dot products;",
        "the product dominates, and it reads only each row's leading Laplacian slots (62 of 85 in 2D, of",
        "which about 48 couple on a lattice; the others lie up to half a skin beyond the radius, and",
        "may couple before the next rebuild). Op sums leave out the control-flow thunks (while, cond),",
        "whose spans hold their bodies' ops.",
        "",
        "## The largest ops of each row (ms per step, op_name)",
        "",
    ]
    for r in rows:
        lines.append(f"- {r['label']}, {r['variant']}: " + "; ".join(
            f"{name} {ms:.2f} ({op.split('/')[-1] if op else '-'}{', in CG loop' if 'while' in op else ''})"
            for name, ms, op in r["top"]))
    lines += ["", "## Coarse correction: triangular solves against a formed inverse", "",
              "| coarse cells | 32 x cho_solve ms | inverse formed + 32 products ms | ratio |", "|---|---|---|---|"]
    for nc, solves, inverse in coarse:
        lines.append(f"| {nc} | {solves:.2f} | {inverse:.2f} | {inverse / solves:.2f} |")
    lines += ["", "pressure.py applies the formed inverse (one small dense product per CG iteration)."]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
