"""Reference runs in float64 for a refactor that must not change behaviour.

    .venv/bin/python tools/reference_runs.py record /tmp/before.npz   # before the first move
    .venv/bin/python tools/reference_runs.py compare /tmp/before.npz  # after: bit for bit or 1e-12

Five runs, each small enough for a minute on 2 cores: a dam break (checked run), a drop with
surface tension (checked run), a two-member sweep, the gradient of a rollout's loss with respect
to every traced parameter, and a CLI run stopped and resumed. Each is a dict of arrays; `compare`
reports the largest difference of each array and fails above 1e-12 (absolute, m, Pa or the
gradient's own unit, relative to its scale).
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import jax
import jax.numpy as jnp
import numpy as np

import jaxmps

F64 = {"solver.compile.precision": "float64", "solver.pressure.cg_tol": 1e-12}


def dam_break():
    case = jaxmps.cases.get("dam-break-2d").override({"scene.l0": 0.04, "time.dt": 1e-3, "time.chunk_steps": 20,
                                                      **F64})
    r = jaxmps.Simulation(case).run(n_steps=60)
    return {"position": r.state.position, "pressure": r.state.pressure,
            "probe": r.probes["right-wall-pressure"]}


def drop():
    case = jaxmps.cases.get("drop-coarse-2d").override({"time.chunk_steps": 10})
    r = jaxmps.Simulation(case).run(n_steps=30)
    return {"position": r.state.position, "velocity": r.state.velocity, "probe": r.probes["column"]}


def sweep():
    case = jaxmps.cases.get("parametric-2d").override({"scene.l0": 0.05, "time.dt": 0.005, "time.settle": 0.1,
                                                       "time.chunk_steps": 10, **F64})
    r = jaxmps.sweep.run(case, {"motion.heave_omega": [7.5, 8.6]}, t_end=0.2, batch_size=2)
    b = r.batch
    return {"position": np.asarray(b.state.position), **{f"probe-{k}-{m}": v[m] for k, v in b.probes.items()
                                                       for m in range(2)}}


def gradient():
    sim = jaxmps.Simulation(jaxmps.cases.get("drop-coarse-2d"))
    loss = lambda p: jnp.mean(sim.rollout(p, n_steps=20).probes["column"] ** 2)
    g = jax.grad(loss)(sim.params())
    return {f"d_{k}": np.asarray(v) for k, v in g._asdict().items()}


def resumed():
    with tempfile.TemporaryDirectory() as tmp:
        sets = ["--set", "scene.l0=0.05", "--set", "time.dt=0.005", "--set", "time.settle=0.1", "--set",
                "time.chunk_steps=10", "--set", 'solver.compile.precision="float64"', "--set", "solver.pressure.cg_tol=1e-12"]
        base = [sys.executable, "-m", "jaxmps", "run", "parametric-2d", "-o", tmp, "--quiet", "--no-plots", *sets]
        subprocess.run([*base, "--set", "time.t_end=0.1"], check=True, capture_output=True)
        subprocess.run([*base, "--set", "time.t_end=0.2", "--resume"], check=True, capture_output=True)
        with h5py.File(Path(tmp) / "run.h5") as f:
            return {"position": f["frames/position"][()], "pressure": f["frames/pressure"][()],
                    **{f"probe-{k}": f[f"probes/{k}"][()] for k in f["probes"]}}


RUNS = {"dam_break": dam_break, "drop": drop, "sweep": sweep, "gradient": gradient, "resumed": resumed}


def main():
    mode, path = sys.argv[1], sys.argv[2]
    if mode == "record":
        out = {f"{name}/{k}": np.asarray(v) for name, fn in RUNS.items() for k, v in fn().items()}
        np.savez(path, **out)
        print(f"recorded {len(out)} arrays in {path}")
        return 0
    ref = dict(np.load(path))
    now = {f"{name}/{k}": np.asarray(v) for name, fn in RUNS.items() for k, v in fn().items()}
    worst = 0.0
    for key in sorted(ref):
        if key not in now:
            print(f"{key}: missing")
            worst = np.inf
            continue
        a, b = ref[key], now[key]
        if a.shape != b.shape:
            print(f"{key}: shape {a.shape} -> {b.shape}")
            worst = np.inf
            continue
        scale = max(1.0, float(np.max(np.abs(a), initial=0.0)))
        diff = float(np.max(np.abs(a - b), initial=0.0)) / scale
        worst = max(worst, diff)
        print(f"{key}: {'bit for bit' if np.array_equal(a, b) else f'{diff:.3g} (relative to max(1, |ref|))'}")
    print(f"worst: {worst:.3g}")
    return 0 if worst <= 1e-12 else 1


if __name__ == "__main__":
    sys.exit(main())
