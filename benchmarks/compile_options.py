"""The A/B behind `solver.compile.cpu_ynn_fusions` (jaxmps/compile.py): XLA's YNNPACK fusions kept or off.

    .venv/bin/python benchmarks/compile_options.py [--quick]

For the 2D still-water tank at l0 = 1/150 m (5,328 particles) and the 3D one at l0 = 0.01 m
(11,548): one step without a neighbour rebuild and one forced rebuild, each compiled both ways
and timed in turn (one call of each per round, medians of 10; 5 for the 3D rebuild). Then a run
that rebuilds as it goes: the 3D validation-probe Faraday case at l0 = 0.04 m (11,048 particles,
dt 4 ms), 50 steps of warm-up and then 6 chunks of 50 steps for each setting in turn, ms per step
the median over chunks (`--quick`: the 2D rows only). Writes benchmarks/results/compile_options.md.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).parent))
import timing  # noqa: E402

from jaxmps import cases  # noqa: E402
from jaxmps.params import of_model  # noqa: E402
from jaxmps import scene as sc  # noqa: E402
from jaxmps.compile import jit  # noqa: E402
from jaxmps.config import Solver
from jaxmps.params import Fluid  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402
from jaxmps.step import make_model  # noqa: E402


def step_and_rebuild(label, scene, dt):
    model = make_model(scene, Fluid(), Solver(), dt)
    sim = Simulation(model, 40)
    r = sim.run(n_steps=40)
    state, nbrs, phys, b = r.state, r.neighbors, of_model(model), sim.model.neighbors
    forced = nbrs.set(reference_position=nbrs.reference_position + 1e3)  # far away: the update rebuilds
    fns = {}
    for keep in (True, False):
        fns[keep] = (jit(lambda st, nb: sim.step_fn(st, nb, phys)[0].position, ynn_fusions=keep),
                     jit(lambda x, nb: b.update(x, nb).idx, ynn_fusions=keep))
    step = timing.paired({k: (lambda f=f: f[0](state, nbrs)) for k, f in fns.items()}, 10)
    rebuild = timing.paired({k: (lambda f=f: f[1](state.position, forced)) for k, f in fns.items()},
                            5 if scene.dimension == 3 else 10)
    return dict(label=label, particles=scene.n_particles, step_on=step[True] * 1e3, step_off=step[False] * 1e3,
                rebuild_on=rebuild[True] * 1e3, rebuild_off=rebuild[False] * 1e3)


def faraday_run(name="faraday-validation-probe-3d", l0=0.04, dt=0.004, chunk=50, chunks=6):
    runs = {}
    for keep in (True, False):
        c = cases.get(name).override({"scene.l0": l0, "time.dt": dt, "solver.compile.cpu_ynn_fusions": keep})
        setup = c.build()
        scene, model, probes = setup.scene, setup.model, setup.probes
        sim = Simulation(setup, chunk)
        r = sim.run(state=setup.start, n_steps=chunk)  # compiles
        runs[keep] = [sim, r]
    per_step = {keep: [] for keep in runs}
    rebuilt = 0  # chunks in which jaxmps's setting rebuilt the list (the other follows the same flow)
    for _ in range(chunks):
        for keep, entry in runs.items():
            sim, r = entry
            t0 = time.perf_counter()
            new = sim.run(state=r.state, neighbors=r.neighbors, n_steps=chunk)
            jax.block_until_ready(new.state.position)
            per_step[keep].append((time.perf_counter() - t0) / chunk)
            if not keep:
                rebuilt += int(bool((new.neighbors.reference_position != r.neighbors.reference_position).any()))
            entry[1] = new
    return dict(label=f"{name}, l0 = {l0} m, {chunks} x {chunk} steps", particles=scene.n_particles,
                on=statistics.median(per_step[True]) * 1e3, off=statistics.median(per_step[False]) * 1e3,
                chunks_rebuilt=rebuilt, chunks=chunks)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the 2D rows only")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "compile_options.md"))
    args = ap.parse_args()
    rows = [step_and_rebuild("2D tank, l0 = 1/150 m", sc.tank((1.0, 0.4), 0.2, 1 / 150), 1 / 1500)]
    if not args.quick:
        rows.append(step_and_rebuild("3D tank, l0 = 0.01 m", sc.tank((0.2, 0.2, 0.2), 0.1, 0.01), 1e-3))
    for r in rows:
        print(r, flush=True)
    run = None if args.quick else faraday_run()
    print(run, flush=True)
    lines = [
        "# XLA's YNNPACK fusions on the CPU: kept or off (`solver.compile.cpu_ynn_fusions`, jaxmps/compile.py)",
        "",
        f"Made by `.venv/bin/python benchmarks/compile_options.py{' --quick' if args.quick else ''}` on "
        f"{platform.machine()}, {jax.default_backend()}, jax {jax.__version__}, Python {platform.python_version()}. "
        "Each pair compiled from the same function both ways and timed in turn (one call of each per round, "
        "medians), so both see the same machine load. `kept`: XLA's default; `off`: jaxmps's default.",
        "",
        "| scene | particles | step ms, kept | step ms, off | ratio | rebuild ms, kept | rebuild ms, off | ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['label']} | {r['particles']} | {r['step_on']:.1f} | {r['step_off']:.1f} | "
                     f"{r['step_off'] / r['step_on']:.2f} | {r['rebuild_on']:.1f} | {r['rebuild_off']:.1f} | "
                     f"{r['rebuild_off'] / r['rebuild_on']:.2f} |")
    if run is not None:
        lines += ["", "A run that rebuilds as it goes (chunks of the two settings in turn, ms per step the median "
                  "over chunks; the neighbour list was rebuilt in "
                  f"{run['chunks_rebuilt']} of the {run['chunks']} chunks):", "",
                  "| run | particles | ms per step, kept | ms per step, off | ratio |", "|---|---|---|---|---|",
                  f"| {run['label']} | {run['particles']} | {run['on']:.1f} | {run['off']:.1f} | "
                  f"{run['off'] / run['on']:.2f} |"]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
