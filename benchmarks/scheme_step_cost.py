"""The step's cost by scheme: the stable scheme's still-tank step against the paper's, timed in turn.

    .venv/bin/python benchmarks/scheme_step_cost.py [--quick] [--settle 0.5]

The still-water tank of benchmarks/step_cost.py (1.0 m wide, 0.2 m deep, dt = l0 / 10 s) at
l0 = 0.00625 and 1/275 m (6,002 and 16,628 particles on the square lattice), built by each
scheme (`solver.method.scheme`: the stable one packs the fluid hexagonally, so the particle counts
differ by a few per cent) and advanced `--settle` seconds (0.5) of plain steps from its lattice.
Then one step of each is timed in turn (timing.paired: one call of each per round, medians after
warm-up, block_until_ready), with its CG iterations at that state:
most of the difference is the pressure solve's iteration count, which the paper's step-to-step
pressure alternation keeps high. Writes benchmarks/results/scheme_step_cost.md.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path
from typing import Callable, NamedTuple

os.environ["JAXMPS_CACHE_DIR"] = "off"  # compile times here are compiles

import jax

sys.path.insert(0, str(Path(__file__).parent))
import timing  # noqa: E402

from jaxmps import scene as sc  # noqa: E402
from jaxmps.params import of_model  # noqa: E402
from jaxmps.compile import jit  # noqa: E402
from jaxmps.config import Solver
from jaxmps.params import Fluid  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402
from jaxmps.step import make_model  # noqa: E402

SCHEMES = ("paper", "stable")


class Prepared(NamedTuple):
    """One scheme's tank, ready to time."""

    step: Callable  # one step from the prepared state, returning an array to wait for
    particles: int
    cg_iterations: int  # of the timed step
    compile_s: float
    note: str  # why the stepping stopped early, or ""


def prepared(scheme, l0, settle_s) -> Prepared:
    """One scheme's tank stepped `settle_s` from its lattice. A run that stops before that is
    timed from its last good state, and says so."""
    solver = Solver().replace(scheme=scheme)
    scene = sc.tank((1.0, 0.4), 0.2, l0, packing=solver.fluid_packing(2))
    dt = l0 / 10
    model = make_model(scene, Fluid(), solver, dt)
    n = max(1, int(round(settle_s / dt)))
    sim = Simulation(model, min(n, 100))
    r = sim.run(n_steps=n)
    note = "" if r.ok else f"{scheme} at l0 = {l0:.5g}: {r.message.split(';')[0]}; timed from its last good state"
    state, nbrs, phys = r.state, r.neighbors, of_model(model)
    step = jit(lambda st, nb: sim.step_fn(st, nb, phys), ynn_fusions=solver.compile.cpu_ynn_fusions)
    _, compile_s = timing.timed(lambda: step(state, nbrs)[0].position, 1)
    iters = int(step(state, nbrs)[2].cg_iterations)
    return Prepared(lambda: step(state, nbrs)[0].position, scene.n_particles, iters, compile_s, note)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="l0 = 0.00625 m only")
    ap.add_argument("--settle", type=float, default=0.5, help="seconds stepped from the lattice before timing")
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "scheme_step_cost.md"))
    args = ap.parse_args()
    rows = []
    for l0 in ([0.00625] if args.quick else [0.00625, 1 / 275]):
        prep = {s: prepared(s, l0, args.settle) for s in SCHEMES}
        med = timing.paired({s: prep[s].step for s in SCHEMES}, args.repeats)
        rows.append((l0, prep, med))
        print(l0, {s: (prep[s].particles, prep[s].cg_iterations, round(med[s] * 1e3, 2)) for s in SCHEMES}, flush=True)
    lines = ["# The step's cost by scheme (still-water tank, float32, CPU)", "",
             f"Made by `.venv/bin/python benchmarks/scheme_step_cost.py{' --quick' if args.quick else ''} --settle "
             f"{args.settle}` on {platform.processor() or platform.machine()}, {jax.devices()[0].device_kind}, "
             f"jax {jax.__version__}. Each scheme's tank stepped {args.settle} s from its lattice, then one step "
             f"of each timed in turn, medians of {args.repeats} (benchmarks/scheme_step_cost.py).", "",
             "| l0 m | paper: particles | paper: CG iters | paper: step ms | stable: particles | stable: CG iters | "
             "stable: step ms | stable / paper | compile s (paper / stable) |", "|---|---|---|---|---|---|---|---|---|"]
    for l0, prep, med in rows:
        p, s = prep["paper"], prep["stable"]
        lines.append(f"| {l0:.5g} | {p.particles} | {p.cg_iterations} | {med['paper'] * 1e3:.1f} | {s.particles} | "
                     f"{s.cg_iterations} | {med['stable'] * 1e3:.1f} | {med['stable'] / med['paper']:.2f} | "
                     f"{p.compile_s:.1f} / {s.compile_s:.1f} |")
    notes = [f"- {p.note}." for _, prep, _ in rows for p in prep.values() if p.note]
    if notes:
        lines += [""] + notes
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
