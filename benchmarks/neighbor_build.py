"""Neighbour-list rebuild against the step: the sorted cell-list build and jax-md's, in turn.

    .venv/bin/python benchmarks/neighbor_build.py [--quick] [--out results/neighbor_build.md]

For each scene (the still-water tanks of step_cost.py, settled 40 steps) and each builder
(`solver.neighbors.neighbor_list`): a forced rebuild (the list's reference moved far away, so the update
rebuilds and orders the rows) and the step without a rebuild, timed in turn (`timing.paired`,
medians after warm-up, float32), and their ratio. Both builders must give the same pair sets
(checked). Then a flowing 3D scene, the dam break of dam_break_impact.py (3D box 1.0 x 0.2 x
0.6 m, l0 = 0.025 m), run for 0.4 s with the default builder: how many steps rebuilt, and the
rebuilds' share of the run's cost per simulated second. `--quick`: the two smaller 3D tanks only.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import pathlib
import platform
import sys
import time

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import timing  # noqa: E402

from jaxmps import cases, scene as sc  # noqa: E402
from jaxmps.params import of_model  # noqa: E402
from jaxmps.compile import jit  # noqa: E402
from jaxmps.config import Solver
from jaxmps.params import Fluid  # noqa: E402
from jaxmps.neighbors import builder_for  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402
from jaxmps.step import make_model, stepper  # noqa: E402

HERE = pathlib.Path(__file__).parent
SCENES = [("2D l0=0.00625", (1.0, 0.4), 0.2, 0.00625, 6.25e-4),
          ("2D l0=1/275", (1.0, 0.4), 0.2, 1 / 275, 1 / 2750),
          ("3D l0=0.0125", (0.2, 0.2, 0.2), 0.1, 0.0125, 1.25e-3),
          ("3D l0=0.01", (0.2, 0.2, 0.2), 0.1, 0.01, 1e-3),
          ("3D l0=1/120", (0.2, 0.2, 0.2), 0.1, 1 / 120, 1 / 1200),
          ("3D l0=0.00625", (0.2, 0.2, 0.2), 0.1, 0.00625, 6.25e-4)]


def pair_sets(idx, n):
    return [frozenset(row[row < n].tolist()) for row in np.asarray(idx)]


def tank_row(label, size, depth, l0, dt, repeats):
    scene = sc.tank(size, depth, l0)
    out = dict(label=label, N=scene.n_particles)
    model = make_model(scene, Fluid(), Solver(), dt)
    r = Simulation(model, 40).run(n_steps=40)
    state = r.state
    phys = of_model(model)
    fns, sets = {}, {}
    for name in ("sorted", "jax-md"):
        solver = dataclasses.replace(Solver(), neighbor_list=name)
        builder = builder_for(scene, solver)
        nb = builder.allocate(state.position)
        forced = nb.set(reference_position=nb.reference_position + 1e3)
        update = jit(lambda p, n, b=builder: b.update(p, n).idx)
        fns[f"rebuild {name}"] = lambda u=update, f=forced: u(state.position, f)
        sets[name] = pair_sets(update(state.position, forced), scene.n_particles)
        out[f"K {name}"] = int(nb.idx.shape[1])
        if name == "sorted":
            m = dataclasses.replace(model, solver=solver)
            step = jit(lambda st, n, fn=stepper(m)[1]: fn(st, n, phys)[0].position)
            fns["step"] = lambda s=step, n=nb: s(state, n)
    out["same pairs"] = sets["sorted"] == sets["jax-md"]
    med = timing.paired(fns, repeats)
    out.update({k: 1e3 * v for k, v in med.items()})
    return out


def dam_break_3d(l0=0.025, t_end=0.4):
    c = cases.get("dam-break-2d").at_resolution(l0)
    scene = dataclasses.replace(c.scene, dimension=3, tank=(1.0, 0.2, 0.6), blocks=(((0.0, 0.0, 0.0), (0.25, 0.2, 0.5)),))
    c = dataclasses.replace(c, scene=scene, probes=())
    s, model, _ = c.build_parts()
    builder = builder_for(s, model.solver)
    init_fn, step_fn = stepper(model)
    state = init_fn()
    nb = builder.allocate(state.position)
    phys = of_model(model)
    step = jit(lambda st, n: step_fn(st, n, phys)[:2])
    jax.block_until_ready(step(state, nb))
    steps = int(round(t_end / model.dt))
    rebuilds, t0 = 0, time.perf_counter()
    for _ in range(steps):
        new, new_nb = step(state, nb)
        rebuilds += int(not np.array_equal(np.asarray(new_nb.reference_position), np.asarray(nb.reference_position)))
        state, nb = new, new_nb
    wall = time.perf_counter() - t0
    forced = nb.set(reference_position=nb.reference_position + 1e3)
    update = jit(lambda p, n: builder.update(p, n).idx)
    rebuild_s, _ = timing.timed(lambda: update(state.position, forced), 5)
    return dict(N=s.n_particles, dt=model.dt, steps=steps, rebuilds=rebuilds, wall=wall, rebuild_ms=1e3 * rebuild_s,
                overflow=bool(nb.did_buffer_overflow))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(HERE / "results" / "neighbor_build.md"))
    args = ap.parse_args()
    scenes = [s for s in SCENES if s[0] in ("3D l0=0.0125", "3D l0=0.01")] if args.quick else SCENES
    rows = []
    for label, size, depth, l0, dt in scenes:
        r = tank_row(label, size, depth, l0, dt, repeats=5)
        print(r, flush=True)
        rows.append(r)
    db = dam_break_3d()
    print(db, flush=True)
    per_s = db["wall"] / (db["steps"] * db["dt"])
    share = db["rebuilds"] * db["rebuild_ms"] / 1e3 / db["wall"]
    lines = [
        "# Neighbour-list rebuild against the step (CPU, float32)",
        "",
        f"Made by `.venv/bin/python benchmarks/neighbor_build.py{' --quick' if args.quick else ''}` on "
        f"{datetime.date.today()}, {platform.machine()}, {jax.devices()[0].platform}, jax {jax.__version__}.",
        "Still-water tanks settled 40 steps; a forced rebuild (update with the reference moved away, rows",
        "ordered) with each builder and the step without one (default solver, sorted builder), timed in",
        "turn, medians of 5 after warm-up. `same pairs`: both builders give every row the same pair set.",
        "",
        "| scene | particles | K sorted / jax-md | step ms | rebuild sorted ms | rebuild jax-md ms | jax-md / sorted | rebuild / step (sorted) | rebuild / step (jax-md) | same pairs |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['label']} | {r['N']} | {r['K sorted']} / {r['K jax-md']} | {r['step']:.1f} | "
                     f"{r['rebuild sorted']:.1f} | {r['rebuild jax-md']:.1f} | {r['rebuild jax-md'] / r['rebuild sorted']:.1f} | "
                     f"{r['rebuild sorted'] / r['step']:.2f} | {r['rebuild jax-md'] / r['step']:.2f} | {r['same pairs']} |")
    lines += [
        "",
        f"Flowing 3D scene: the dam break (box 1.0 x 0.2 x 0.6 m, column 0.25 x 0.2 x 0.5 m, l0 = 0.025 m, "
        f"{db['N']} particles, dt {db['dt']:.2e} s) for {db['steps']} steps ({db['steps'] * db['dt']:.2f} s) with "
        f"the sorted build: {db['rebuilds']} steps rebuilt ({db['rebuilds'] / db['steps']:.1%}), a rebuild "
        f"{db['rebuild_ms']:.0f} ms; the run {db['wall']:.1f} s, {per_s:.0f} s of computing per simulated second, "
        f"of which the rebuilds about {share:.0%}. Overflow at the end: {db['overflow']}.",
        "",
    ]
    pathlib.Path(args.out).write_text("\n".join(lines))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
