"""The step of this working tree against the step of earlier commits, timed in turn in one run.

    .venv/bin/python benchmarks/step_against.py COMMIT [COMMIT ...] [--quick]

Each commit's `jaxmps/` is taken by `git archive` into a temporary folder and imported under
another name (the package imports itself relatively), so the versions run side by side in one
process and see the same machine load: per scene, the first commit settles the still-water tank
40 steps from the lattice (as benchmarks/step_cost.py), every version compiles its step (the
persistent compilation cache off) and steps from that one state (its positions, velocities,
pressures, in the version's own types, and a neighbour list built from those positions), and then the steps are called in turn,
one call of each per round (medians, block_until_ready). `ratio` is each step over the first
commit's; `max dp` the largest difference of its step's pressure from the first commit's, over
the largest pressure. (The same state for all: the paper's scheme is not stable at rest, and two
settled runs that differ by round-off differ by tens of per cent in pressure after 40 steps.) Scenes: still-water
tanks on the square lattice, 2D of 6,002 and 16,628 particles and 3D of 11,548 (--quick: 6,002
only), which every version steps with its own default scheme.
--own: each version builds its own tank, packed as its default scheme packs it (the stable
scheme's 2D tank is hexagonal: 5,897 and 16,519 particles), and settles it 40 steps itself, so
that a version whose default scheme changed is timed on the scene it runs (`max dp` is then
not a comparison and reads "-").
--l0s L [L ...]: 2D still-water tanks (1.0 m wide, 0.2 m deep, dt = l0 / 10) at these spacings
instead of the scenes above (fractions allowed: 1/275), for how the step grows with N.
--case NAME --l0 L --steps N: whole runs instead of one step, for a scene that flows (its list
rebuilt every few tens of steps, whatever the step keeps between rebuilds paid with it): every
version runs case NAME at spacing L for N steps from its start, the versions in turn, `--repeats`
rounds (default 2); ms per step is the run's wall time over N (compile excluded: each version
runs one chunk first), with the mean CG iterations per step.
Writes benchmarks/results/step_against.md (or --out; --own: own/step_against.md; --case:
run_against.md).
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import platform
import subprocess
import sys
import tempfile
from fractions import Fraction
from pathlib import Path
from typing import Callable, NamedTuple

os.environ["JAXMPS_CACHE_DIR"] = "off"  # compile times are compiles

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import timing  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENES = [("2D l0=0.00625", (1.0, 0.4), 0.2, 0.00625, 6.25e-4),
          ("2D l0=1/275", (1.0, 0.4), 0.2, 1 / 275, 1 / 2750),
          ("3D l0=0.01", (0.2, 0.2, 0.2), 0.1, 0.01, 1e-3)]


def package(commit: str, folder: Path) -> str:
    """Import name of `commit`'s jaxmps, extracted under `folder` ("jaxmps" for the working tree)."""
    if commit == "worktree":
        return "jaxmps"
    name = f"jaxmps_{commit[:10]}"
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "jaxmps"], check=True,
                             capture_output=True).stdout
    target = folder / name
    target.mkdir()
    subprocess.run(["tar", "-x", "--strip-components=1", "-C", str(target)], input=archive, check=True)
    return name


class Version(NamedTuple):
    """One version's step on one tank."""

    call: Callable  # one step from `state`
    particles: int
    iterations: int  # CG iterations of that step
    compile_s: float
    pressure: jax.Array  # after the step
    state: list  # the leaves of the state it steps from, less a coarse inverse (the versions' grids differ)


class _Api(NamedTuple):
    """What differs between package versions: where Simulation and Fluid live, how a model's
    step reads its parameters and finds its neighbour build, how a case gives its model."""

    Simulation: object
    Fluid: object
    params: Callable  # sim -> the step's parameter argument
    builder: Callable  # sim -> the neighbour build
    scene_and_model: Callable  # case -> (scene, model)


def _api(name: str) -> _Api:
    if importlib.util.find_spec(f"{name}.simulation") is not None:  # the functional core
        simulation = importlib.import_module(f"{name}.simulation")
        params = importlib.import_module(f"{name}.params")
        return _Api(simulation.Simulation, params.Fluid, lambda sim: sim.params(), lambda sim: sim.model.neighbors,
                    lambda case: case.build_parts()[:2])
    simulate = importlib.import_module(f"{name}.simulate")
    config = importlib.import_module(f"{name}.config")
    return _Api(simulate.Simulation, config.Fluid, lambda sim: sim.model.physics(), lambda sim: sim.builder,
                lambda case: case.build()[:2])


def version_step(name: str, extent, depth, l0, dt, start=None, own_packing=False) -> Version:
    """Package `name`'s step on one tank, from `start` (another version's state leaves) when
    given, else from its own settled tank; the tank square, or with `own_packing` packed as the
    version's default scheme packs it (--own)."""
    sc = importlib.import_module(f"{name}.scene")
    config = importlib.import_module(f"{name}.config")
    step = importlib.import_module(f"{name}.step")
    compile_ = importlib.import_module(f"{name}.compile")
    api = _api(name)
    solver = config.Solver()
    # versions before the packings build square tanks only
    packing = ({"packing": solver.fluid_packing(len(extent))} if own_packing and hasattr(solver, "fluid_packing")
               else {})
    scene = sc.tank(extent, depth, l0, **packing)
    model = step.make_model(scene, api.Fluid(), solver, dt)
    sim = api.Simulation(model, 40)
    if start is None:
        state = sim.run(n_steps=40).state
    else:  # the same fields in this version's own types (`start` carries no coarse inverse or space)
        template = sim.init_fn()
        template = template._replace(coarse=None) if hasattr(template, "coarse") else template
        state = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(template), start)
    nbrs = api.builder(sim).allocate(state.position)  # the build depends on the positions alone
    physics = api.params(sim)
    fn = compile_.jit(lambda st, nb: sim.step_fn(st, nb, physics))
    if start is not None and hasattr(state, "coarse"):
        # the coarse inverse or space this version's step forms from the shared start, so that the timed
        # step is one between rebuilds, as a settled run's is
        state = state._replace(coarse=fn(state, nbrs)[0].coarse)
    _, compile_s = timing.timed(lambda: fn(state, nbrs)[0].position, 1)
    new, _, diag = fn(state, nbrs)
    shared = state._replace(coarse=None) if hasattr(state, "coarse") else state
    return Version(lambda: fn(state, nbrs), scene.n_particles, int(diag.cg_iterations), compile_s, new.pressure,
                   jax.tree_util.tree_leaves(shared))


def version_run(name: str, case_name: str, l0: float, n_steps: int) -> Callable:
    """Package `name`'s run of case `case_name` at spacing `l0`: a call runs `n_steps` steps from
    the case's start and returns (wall seconds, mean CG iterations, particles); compiled first."""
    cases = importlib.import_module(f"{name}.cases")
    api = _api(name)
    scene, model = api.scene_and_model(cases.get(case_name).at_resolution(l0))
    sim = api.Simulation(model, min(n_steps, 100))
    sim.run(n_steps=min(n_steps, 100))  # compiles the chunk

    def call():
        r = sim.run(n_steps=n_steps)
        return r.wall_seconds, float(np.mean(r.diagnostics["cg_iterations"])), scene.n_particles

    return call


def main_runs(args, versions, names, head):
    """--case: whole runs of one case, the versions in turn."""
    runs = {v: version_run(names[v], args.case, args.l0, args.steps) for v in versions}
    rounds = {v: [] for v in versions}
    for _ in range(args.repeats):
        for v in versions:
            rounds[v].append(runs[v]())
    base = np.median([w for w, _, _ in rounds[versions[0]]])
    lines = [
        f"# Whole runs against earlier commits: {args.case} at l0 = {args.l0:g} m, {args.steps} steps (float32, CPU)",
        "",
        f"Made by `.venv/bin/python benchmarks/step_against.py {' '.join(args.commits)} --case {args.case} "
        f"--l0 {args.l0:g} --steps {args.steps} --repeats {args.repeats}` on {platform.processor() or platform.machine()}, "
        f"{jax.devices()[0].device_kind}, jax {jax.__version__}, Python {sys.version.split()[0]}; `worktree` is the "
        f"working tree (HEAD {head}). Each version runs the case from its start with its own defaults (neighbour "
        "rebuilds and all that the step does at them included), the versions in turn, one run each per round; "
        "ms per step: the run's wall time over its steps, per round; `ratio`: medians over the first commit's.",
        "",
        "| version | particles | ms per step, each round | ratio | mean CG iterations |",
        "|---|---|---|---|---|",
    ]
    for v in versions:
        walls = [w for w, _, _ in rounds[v]]
        lines.append(f"| {v} | {rounds[v][0][2]} | {' / '.join(f'{w / args.steps * 1e3:.1f}' for w in walls)} | "
                     f"{np.median(walls) / base:.2f} | {rounds[v][0][1]:.1f} |")
        print(lines[-1], flush=True)
    out = args.out or str(Path(__file__).parent / "results" / "run_against.md")
    Path(out).write_text("\n".join(lines) + "\n")
    print("wrote", out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("commits", nargs="+", help="commits to time against the working tree (the first is the baseline)")
    ap.add_argument("--quick", action="store_true", help="the 6,002-particle tank only")
    ap.add_argument("--repeats", type=int, default=None, help="rounds (default 15; --case: 2)")
    ap.add_argument("--own", action="store_true",
                    help="each version on its own default tank, settled by itself (see the module text)")
    ap.add_argument("--case", default=None, help="whole runs of this case instead of one step (see the module text)")
    ap.add_argument("--l0", type=float, default=0.005, help="--case: the particle spacing, m")
    ap.add_argument("--steps", type=int, default=300, help="--case: steps per run")
    ap.add_argument("--l0s", nargs="+", default=None, metavar="L",
                    help="2D still tanks at these spacings (m; 1/275 allowed) instead of the default scenes")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.repeats is None:
        args.repeats = 2 if args.case is not None else 15
    out = args.out or str(Path(__file__).parent / "results" / ("own/step_against.md" if args.own else "step_against.md"))
    versions = [*args.commits, "worktree"]
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    rows = []
    with tempfile.TemporaryDirectory(prefix="jaxmps-versions-") as tmp:
        sys.path.insert(0, tmp)
        names = {v: package(v, Path(tmp)) for v in versions}
        if args.case is not None:
            return main_runs(args, versions, names, head)
        scenes = SCENES[:1] if args.quick else SCENES
        if args.l0s:
            spacings = {x: float(Fraction(x)) for x in args.l0s}
            scenes = [(f"2D l0={x}", (1.0, 0.4), 0.2, l0, l0 / 10) for x, l0 in spacings.items()]
        for label, extent, depth, l0, dt in scenes:
            first = version_step(names[versions[0]], extent, depth, l0, dt, own_packing=args.own)
            built = {versions[0]: first, **{v: version_step(names[v], extent, depth, l0, dt,
                                                            None if args.own else first.state, args.own)
                                            for v in versions[1:]}}
            medians = timing.paired({v: built[v].call for v in versions}, args.repeats)
            base = medians[versions[0]]
            for v in versions:
                b = built[v]
                dp = (None if args.own else  # each version on its own state: nothing to compare
                      float(jnp.max(jnp.abs(b.pressure - first.pressure)) / jnp.max(jnp.abs(first.pressure))))
                rows.append(dict(scene=label, version=v, particles=b.particles, ms=medians[v] * 1e3,
                                 ratio=medians[v] / base, iters=b.iterations, compile=b.compile_s, dp=dp))
                print(rows[-1], flush=True)
    lines = [
        "# The step against earlier commits (still-water tank, float32, CPU, solver defaults)",
        "",
        f"Made by `.venv/bin/python benchmarks/step_against.py {' '.join(args.commits)}{' --own' if args.own else ''}"
        f"{' --l0s ' + ' '.join(args.l0s) if args.l0s else ''}` on "
        f"{platform.processor() or platform.machine()}, {jax.devices()[0].device_kind}, jax {jax.__version__}, "
        f"Python {sys.version.split()[0]}; `worktree` is the working tree (HEAD {head}).",
        (f"Every version steps from its own default tank (packed as its default scheme packs it), settled 40 steps "
         "by itself; the versions are called in turn, " if args.own else
         f"Every version steps from the state of {versions[0]}'s tank settled 40 steps; the versions are called in turn, ") +
        f"one call each per round, {args.repeats} rounds, medians after warm-up (block_until_ready). `ratio`: over "
        f"{versions[0]}; `max dp`: the largest difference of the step's pressure from {versions[0]}'s, over the largest "
        "pressure. `compile s`: the first call minus one run, persistent cache off.",
        "",
        "| scene | version | particles | step ms | us/particle-step | ratio | CG iterations | max dp | compile s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['version']} | {r['particles']} | {r['ms']:.1f} | "
                     f"{r['ms'] * 1e3 / r['particles']:.2f} | {r['ratio']:.2f} | "
                     f"{r['iters']} | {'-' if r['dp'] is None else format(r['dp'], '.1e')} | {r['compile']:.1f} |")
    Path(out).write_text("\n".join(lines) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main()
