"""What the walls cost: the same tank with a wall-particle lattice and with walls as planes.

    .venv/bin/python benchmarks/wall_cost.py [--case faraday-validation-probe-3d] [--l0 0.04 0.02]
                                             [--steps 200] [--repeats 3] [--out results/wall_cost.md]

Each row is the case at spacing l0 (dt scaled with it), started from its lattice without
settling (the paper's Fig. 4 forcing on: the list rebuilt as the lattice settles and the tank
heaves, rebuilds and everything the step does at them included), run `--steps` steps; both wall
models of one l0 are compiled first (one chunk each) and then run in turn, one run of each per
round (`--repeats` rounds). ms per step: each round's wall time over its steps (block_until_ready:
the run loop waits for every chunk), the median; us per fluid particle-step: that over the fluid
particles; ratio: the wall-particle run's median over the planes'. The persistent compilation
cache is off (`compile s` is the first chunk's time less a run's share). Step memory: XLA's analysis
of one compiled step (arguments, outputs and temporaries).
"""
from __future__ import annotations

import argparse
import datetime
import os
import pathlib
import platform
import statistics
import sys
import time

os.environ["JAXMPS_CACHE_DIR"] = "off"

import jax
import numpy as np

from jaxmps import casefile, cases
from jaxmps.setup import build
from jaxmps.simulation import Simulation

HERE = pathlib.Path(__file__).parent


def prepare(case_name, l0, walls, steps):
    case = casefile.apply_sets(cases.get(case_name).at_resolution(l0), [f'scene.walls="{walls}"', "time.settle=0"])
    setup = build(case, settle_start=False)
    chunk = min(steps, 100)
    sim = Simulation(setup, chunk_steps=chunk)
    t0 = time.perf_counter()
    first = sim.run(n_steps=chunk)
    compile_s = time.perf_counter() - t0
    assert first.ok, first.message

    # XLA's memory of one compiled step (arguments, outputs, temporaries): how far N can grow
    step_fn = sim.step_fn
    nbrs = sim.model.neighbors.allocate(setup.start.position)
    mem = jax.jit(step_fn).lower(setup.start, nbrs, setup.params).compile().memory_analysis()
    memory_mb = float("nan") if mem is None else (mem.argument_size_in_bytes + mem.output_size_in_bytes
                                                  + mem.temp_size_in_bytes) / 2**20

    def call():
        r = sim.run(n_steps=steps)
        assert r.ok, r.message
        return r.wall_seconds, float(np.mean(r.diagnostics["cg_iterations"]))

    return setup.scene, call, compile_s, memory_mb


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="faraday-validation-probe-3d")
    ap.add_argument("--l0", type=float, nargs="+", default=[0.04, 0.02])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(HERE / "results" / "wall_cost.md"))
    a = ap.parse_args()
    lines = [f"# What the walls cost: {a.case}, wall particles against walls as planes (float32, CPU)", "",
             f"Made by `.venv/bin/python benchmarks/wall_cost.py {' '.join(sys.argv[1:])}` on {datetime.date.today()}, "
             f"{platform.machine()}, {os.cpu_count()} cores, {jax.devices()[0].device_kind}, jax {jax.__version__}. "
             f"{a.steps} steps from the case's lattice (not settled), the two wall models in turn, {a.repeats} rounds; "
             "medians. What each column is: the docstring of benchmarks/wall_cost.py.", "",
             "| l0 m | walls | fluid | particles | ms per step, each round | ms per step | us per fluid particle-step | "
             "CG | compile s | step memory MB | particles / planes |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for l0 in a.l0:
        runs = {w: prepare(a.case, l0, w, a.steps) for w in ("particles", "planes")}
        rounds = {w: [] for w in runs}
        for _ in range(a.repeats):
            for w, (_, call, _, _) in runs.items():
                rounds[w].append(call())
        med = {w: statistics.median(s for s, _ in rounds[w]) / a.steps for w in runs}
        for w, (scene, _, compile_s, memory_mb) in runs.items():
            per = med[w]
            share = compile_s - per * min(a.steps, 100)
            lines.append(f"| {l0:g} | {w} | {scene.n_fluid} | {scene.n_particles} | "
                         f"{' / '.join(f'{s / a.steps * 1e3:.1f}' for s, _ in rounds[w])} | {per * 1e3:.1f} | "
                         f"{per / scene.n_fluid * 1e6:.2f} | {rounds[w][0][1]:.1f} | {share:.0f} | {memory_mb:.0f} | "
                         f"{med['particles'] / med[w]:.2f} |")
            print(lines[-1], flush=True)
    pathlib.Path(a.out).write_text("\n".join(lines) + "\n")
    print("wrote", a.out)


if __name__ == "__main__":
    main()
