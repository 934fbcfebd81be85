"""Cost of a batched sweep: time per member-step for batch sizes 1, 2, 4, 8, 16 run as one vmapped
program, against the same members run one after another, with compile times apart; and the
batch as it was compiled before the rebuild decision was taken once per batch (each member's
jax-md `lax.cond`, a select under vmap, so every member rebuilt every step), timed in turn.

    .venv/bin/python benchmarks/sweep_cost.py [--l0 0.02] [--steps 100] [--repeats 3] [--sizes 1,2,4,8,16]

Scene: parametric-2d (1 m x 0.6 m tank, 0.2 m deep, heave at about 2 omega_1), members that
differ in heave frequency. Every figure is the median of `repeats` calls of one jitted chunk of
`steps` steps after a warm-up call, with block_until_ready; compile time is the first call
minus one run. Writes benchmarks/results/sweep_cost.md (device named in it).
"""
from __future__ import annotations

import argparse
import functools
import platform
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxmps import cases, sweep
from jaxmps.params import of_model  # noqa: E402
from jaxmps.compile import jit
from jaxmps.simulation import Simulation, chunk_scan
from timing import timed  # benchmarks/timing.py: these scripts run from this folder


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", default="1,2,4,8,16")
    args = ap.parse_args()
    case = cases.get("parametric-2d").at_resolution(args.l0).override({"time.settle": 0.0,
                                                                        "time.chunk_steps": args.steps})
    setup = case.build()
    scene, model = setup.scene, setup.model
    sim = Simulation(setup, args.steps)
    warm = sim.run(n_steps=args.steps)  # a moving state, not the lattice
    assert warm.ok, warm.message
    state = warm.state
    base = case.motion.heave_omega
    stop = jnp.int32(int(state.step) + args.steps)
    rows = []
    for b in (int(s) for s in args.sizes.split(",")):
        omegas = list(base * np.linspace(0.9, 1.1, b)) if b > 1 else [base]
        mem = sweep.members(case, {"motion.heave_omega": omegas})
        states = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (b, *jnp.shape(a))), state)
        nbrs = sim._allocate_batch(np.broadcast_to(np.asarray(state.position), (b, *state.position.shape)), 0)
        stops = jnp.full(b, stop)
        batched, batched_compile = timed(lambda: sim.batch_chunk(states, nbrs, mem.params, stops)[0],
                                         args.repeats)
        before_chunk = jit(jax.vmap(chunk_scan(sim.step_fn, sim.model, sim.probes, sim.chunk_steps)), ynn_fusions=False)
        before, _ = timed(lambda: before_chunk(states, nbrs, mem.params, stops)[0], args.repeats)
        memory = _memory_per_member(sim.batch_chunk, (states, nbrs, mem.params, stops), b)
        single_nbrs = sim.model.neighbors.allocate(state.position)
        each = [jax.tree_util.tree_map(lambda a, m=m: a[m], mem.params) for m in range(b)]
        seq, seq_compile = timed(lambda: [sim.chunk(state, single_nbrs, e, stop)[0] for e in each],
                                 args.repeats)
        per = lambda t: 1e3 * t / (b * args.steps)
        rows.append((b, per(batched), per(before), per(seq), seq / batched, batched_compile, seq_compile, memory))
        print(f"B = {b}: batched {per(batched):.2f} ms per member-step (before {per(before):.2f}), one after another "
              f"{per(seq):.2f}; compile {batched_compile:.1f} s / {seq_compile:.1f} s; {memory}", flush=True)
    device = jax.devices()[0]
    out = Path(__file__).parent / "results" / "sweep_cost.md"
    out.parent.mkdir(exist_ok=True)
    lines = ["# Sweep cost: batched (vmap) against one after another",
             "",
             f"Command: `.venv/bin/python benchmarks/sweep_cost.py --l0 {args.l0} --steps {args.steps} "
             f"--repeats {args.repeats} --sizes {args.sizes}`",
             f"Device: {device.platform} ({device.device_kind}), {jax.device_count()} device(s), "
             f"{platform.processor() or platform.machine()}; jax {jax.__version__}, Python {sys.version.split()[0]}",
             f"Scene: parametric-2d at l0 = {args.l0} m ({scene.n_particles} particles, {scene.n_fluid} fluid), "
             f"members differ in heave frequency; medians of {args.repeats} chunks of {args.steps} steps after warm-up.",
             "",
             "| batch B | batched [ms / member-step] | batched before [ms / member-step] | one after another "
             "[ms / member-step] | speed-up | compile batched [s] | compile single [s] | memory per member |",
             "|---|---|---|---|---|---|---|---|"]
    for b, pb, pbb, ps, ratio, cb, cs, memory in rows:
        lines.append(f"| {b} | {pb:.2f} | {pbb:.2f} | {ps:.2f} | {ratio:.2f} | {cb:.1f} | {cs:.1f} | {memory} |")
    lines += ["", "`speed-up`: one after another over batched. `batched before`: the same batch compiled with "
              "each member's own rebuild `lax.cond`, which vmap turns into a select (every member rebuilt "
              "every step). `memory per member`: XLA's compiled-memory analysis of the batched chunk "
              "(arguments, outputs and temporaries) over B. On a GPU the batch is what fills the device."]
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


def _memory_per_member(fn, args, b) -> str:
    """XLA's memory analysis of the compiled batched chunk, per member ("n/a" where the backend
    gives none)."""
    try:
        m = fn.lower(*args).compile().memory_analysis()
        total = m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
        return f"{total / b / 2**20:.1f} MiB"
    except Exception:  # noqa: BLE001 (not every backend or version reports it)
        return "n/a"


if __name__ == "__main__":
    main()
