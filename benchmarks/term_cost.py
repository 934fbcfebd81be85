"""What each optional term costs: ms per step of the 2D tank with one term switched on at a time.

    .venv/bin/python benchmarks/term_cost.py [--l0 0.02] [--steps 100] [--repeats 5]

Scene: parametric-2d's tank (1 m x 0.2 m water, a 3 mm mode-1 wave) at rest, float32. Variants:
the bare tank (no motion, no surface tension), + heave, + sway, + surface tension, all three,
and the solver variants (classic gradient, classic kernel, float64). Every figure is the median of
`repeats` calls of one jitted chunk of `steps` steps after a warm-up call (block_until_ready),
the variants called in turn (one chunk of each per round), so the ratios to the bare tank see
the same machine load; compile time is the first call minus one run (persistent cache off). Which terms a run compiled in is recorded in its output file
(/config attrs compiled_*, from Model.terms). Writes benchmarks/results/term_cost.md.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

os.environ["JAXMPS_CACHE_DIR"] = "off"  # compile times are compiles

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).parent))
import timing  # noqa: E402

from jaxmps import casefile, cases  # noqa: E402
from jaxmps.params import of_model  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402

VARIANTS = {
    "bare tank": [],
    "+ heave": ["motion.heave_amplitude=0.05", "motion.heave_omega=8.29"],
    "+ sway": ["motion.sway_amplitude=0.0002", "motion.sway_omega=4.14", "motion.sway_duration=2.0"],
    "+ surface tension": ["fluid.surface_tension=0.0728"],
    "+ heave + sway + surface tension": ["motion.heave_amplitude=0.05", "motion.heave_omega=8.29",
                                         "motion.sway_amplitude=0.0002", "motion.sway_omega=4.14",
                                         "motion.sway_duration=2.0", "fluid.surface_tension=0.0728"],
    "classic gradient": ['solver.operators.gradient="classic"'],
    "classic kernel": ['solver.operators.kernel="classic"'],
    "float64": ['solver.compile.precision="float64"'],
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    base = ["motion.heave_amplitude=0.0", "motion.heave_omega=0.0", "time.settle=0.0", f"scene.l0={args.l0}",
            f"time.dt={2e-3 * args.l0 / 0.02}"]
    built = {}
    for label, sets in VARIANTS.items():
        case = casefile.apply_sets(cases.get("parametric-2d"), base + sets)
        setup = case.build()
        scene, model, probes = setup.scene, setup.model, setup.probes
        sim = Simulation(setup, args.steps)
        state = setup.start
        nbrs = sim.model.neighbors.allocate(state.position, extra_capacity=32)

        def call(sim=sim, state=state, nbrs=nbrs, physics=setup.params):
            return sim.chunk(state, nbrs, physics, jnp.int32(10**9))
        # the first call compiles (the persistent cache is off above) and gives the CG iterations
        t0 = time.perf_counter()
        out = jax.block_until_ready(call())
        built[label] = (call, model, scene, time.perf_counter() - t0, float(jnp.mean(out[4][0].cg_iterations)))
    # the variants called in turn, one chunk of each per round: ratios under the same machine load
    medians = timing.paired({k: v[0] for k, v in built.items()}, args.repeats)
    rows = []
    for label, (call, model, scene, first, iters) in built.items():
        terms = model.terms
        compiled = ", ".join(k for k in ("surface_tension", "heave", "sway") if terms[k]) or "-"
        # compile time: the first call minus a run
        rows.append((label, compiled, scene.n_particles, 1000 * medians[label] / args.steps,
                     max(first - medians[label], 0.0), iters))
    ref = rows[0][3]
    device = f"{jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), jax {jax.__version__}"
    md = ["# Cost of each optional term (2D tank)", "",
          f"Made by `benchmarks/term_cost.py --l0 {args.l0}` on {device}: medians of {args.repeats} chunks of "
          f"{args.steps} steps after warm-up, the variants called in turn (one chunk of each per round).", "",
          "| variant | compiled terms | particles | ms per step | / bare tank | compile s | CG iterations |",
          "|---|---|---|---|---|---|---|"]
    for label, compiled, n, ms, comp, iters in rows:
        md.append(f"| {label} | {compiled} | {n} | {ms:.2f} | {ms / ref:.2f} | {comp:.1f} | {iters:.0f} |")
    out = Path(__file__).parent / "results" / "term_cost.md"
    out.write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
