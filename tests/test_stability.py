"""Stability at the extremes , the fast part: escape, a falling drop without walls,
hard forcing, shallow and coarse water. Each run either completes with its checks or stops
with a message naming the cause, the step and the time, and what it wrote is finite. The long
runs and the envelope map are in benchmarks/stability.py (docs/stability.md).

Tolerances (float32): still water settled for 0.5 s and run for 1 s keeps its particle count
and its mean level within 0.25 l0 of the lattice start (measured +0.04 l0 at 3 layers, -0.02 l0
at 4; the paper's scheme sank 0.07-0.08 l0), and the largest particle speed over the last 100
steps below 15% of sqrt(g h): a stability bound, not an accuracy one (measured 3.3% at 3 layers,
3.7% at 4, 0.86% for the 10-layer still-water-2d case under the same settling; the paper's
scheme 5% / 10% / 9%, its surface particles' jitter, docs/method-choices.md)."""
import math
import subprocess
import sys

import h5py
import numpy as np
import pytest

from jaxmps import casefile, cases, sweep
from jaxmps.checks import ESCAPED, OK
from jaxmps.simulation import Simulation


def test_a_particle_thrown_out_is_frozen_counted_and_reported():
    """One surface particle thrown up at 5 m/s leaves the domain's head-room: frozen at its last
    position inside, at rest, out of every pair; counted, reported, and the run goes on with
    the pressure solve converged on every step."""
    c = casefile.apply_sets(cases.get("still-water-2d"), ["time.dt=5e-4"])
    scene, model, probes = c.build_parts()
    sim = Simulation(model, 100, probes)
    state = sim.init_fn()
    fluid = np.arange(scene.n_particles) < scene.n_fluid
    top = int(np.argmax(np.where(fluid, scene.position[:, 1] - 0.01 * np.abs(scene.position[:, 0] - 0.5), -9)))
    state = state._replace(velocity=state.velocity.at[top, 1].set(5.0))
    r = sim.run(t_end=0.6, state=state)
    assert r.status == OK, r.message
    assert "1 fluid particle(s) left the domain" in r.message
    assert r.diagnostics["escaped"][0] == 0 and r.diagnostics["escaped"][-1] == 1
    assert bool(r.state.escaped[top]) and int(np.sum(np.asarray(r.state.escaped))) == 1
    assert np.all(np.asarray(r.state.velocity[top]) == 0.0)
    assert sim.model.neighbors.inside_domain(np.asarray(r.state.position[top])[None])[0]
    assert np.all(r.diagnostics["cg_residual"] <= model.solver.pressure.cg_tol)
    for v in r.probes.values():
        assert np.all(np.isfinite(v))


def test_a_falling_drop_without_walls_stops_with_its_cause_and_a_finite_file(tmp_path):
    """A drop under gravity with no walls falls out of its domain: the run stops when more than
    solver.checks.max_escaped of it has left, says so with step and time, and its file holds only
    finite values up to the last good chunk."""
    r = subprocess.run([sys.executable, "-m", "jaxmps", "run", "drop-coarse-2d", "--set", "gravity=9.81",
                        "--set", "time.t_end=0.5", "--set", "time.dt=4e-4", "-o", "fall", "--quiet"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "left the domain than solver.checks.max_escaped allows" in r.stdout
    assert "stopped at step" in r.stdout and "(t = " in r.stdout
    with h5py.File(tmp_path / "fall/run.h5") as f:
        assert f.attrs["status_code"] == ESCAPED and "left the domain" in f.attrs["status_message"]
        t = f["diagnostics/time"][:]
        # free fall from the drop's bottom (R = 1 cm) to the domain's edge, below
        fall = math.sqrt(2 * (0.042 - 0.01) / 9.81)
        assert 0.5 * fall < t[-1] < 1.5 * fall
        for group in ("diagnostics", "probes", "frames"):
            for name, ds in f[group].items():
                assert np.all(np.isfinite(ds[:].astype(float))), f"{group}/{name}"


def test_hard_forcing_completes_or_stops_clearly():
    """kappa_v = 0.534 (the paper's large case), 0.8 and 1.2 (the fluid leaves the floor for part
    of each cycle), one batch at a coarse 4 layers: every member completes with its fluid count
    and finite histories, or stops with a named cause; no member's history holds a non-finite
    value."""
    c = casefile.apply_sets(cases.get("parametric-2d"), ["scene.l0=0.05", "time.dt=0.004", "time.settle=0.5"])
    w = c.motion.heave_omega
    kappas = np.array([0.534, 0.8, 1.2])
    r = sweep.run(c, {"motion.heave_amplitude": kappas * 9.81 / w**2}, t_end=3.0)
    for m, kappa in enumerate(kappas):
        msg = r.batch.message[m]
        assert r.batch.status[m] == OK or "stopped at step" in msg, (kappa, msg)
        for v in r.batch.probes.values():
            assert np.all(np.isfinite(v[m])), kappa
        for name, v in r.batch.diagnostics[m].items():
            assert np.all(np.isfinite(np.asarray(v, float))), (kappa, name)
        escaped = int(r.batch.diagnostics[m]["escaped"][-1])
        assert escaped <= c.solver.checks.max_escaped * 80 or r.batch.status[m] == ESCAPED
    assert r.batch.status[0] == OK, r.batch.message[0]  # the paper's amplitude survives at this size


@pytest.mark.parametrize("sets, layers", [(["scene.depth=0.06"], 3),  # shallow: h = 3 l0
                                          (["scene.l0=0.05", "time.dt=0.004"], 4)])  # coarse
def test_shallow_and_coarse_still_water_stay_still(sets, layers):
    c = casefile.apply_sets(cases.get("still-water-2d"), [*sets, "time.settle=0.5"])
    setup = c.build()
    scene, model, state = setup.scene, setup.model, setup.start
    assert round(c.scene.depth / c.scene.l0) == layers
    sim = Simulation(setup, 100)
    r = sim.run(t_end=1.0, state=state)
    assert r.status == OK, r.message
    fluid = slice(0, scene.n_fluid)
    assert int(np.sum(np.asarray(r.state.escaped))) == 0
    level = np.mean(np.asarray(r.state.position)[fluid, -1]) - np.mean(scene.position[fluid, -1])
    assert abs(level) < 0.25 * c.scene.l0, level / c.scene.l0
    speed = r.diagnostics["max_speed"][-100:].max()
    assert speed < 0.15 * math.sqrt(9.81 * c.scene.depth), speed
