"""Batched sweeps: a vmapped batch equals separate runs, a failing member does not
take the others down, sharding over two host devices changes nothing, bad members are refused
before anything compiles, and the CLI writes the sweep file and its plots."""
import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from jaxmps import casefile, cases, sweep
from jaxmps.checks import COURANT, ESCAPED, NONFINITE, OK

# 80 fluid particles at l0 = 0.05 m, 5 ms steps, heave on: small enough for a unit test; float64
# with the pressure solved to 1e-12, so that "equal" can be checked tightly; the two-level solve
# forced (the tank is 20 spacings wide), whose coarse space each member forms at its own rebuilds
TINY = ["scene.l0=0.05", "time.dt=0.005", "time.chunk_steps=20", "time.settle=0.0", 'solver.compile.precision="float64"',
        "solver.pressure.cg_tol=1e-12", 'solver.pressure.preconditioner="two-level"']
OMEGAS = [7.0, 8.0, 9.0, 10.0]  # rad/s, around 2 omega_1 = 8.3 rad/s
T_END = 1.0
# Tolerances (float64, cg_tol 1e-12). vmap may evaluate the same arithmetic in another order
# (batched reductions), so members agree with separate runs to round-off amplified through 200
# steps: an earlier build measured 4e-14 m on the wave probes and 3e-8 Pa on a ~2.6 kPa wall
# pressure; on this CPU with jax 0.12.1 they are equal bit for bit (measured 0 on every probe,
# benchmarks/results/sweep_equality.md at l0 = 0.02 m too). Bounds: 1e-10 m and 1e-5 Pa. In
# float32 (cg_tol 1e-5) the same comparison read (earlier build) about 1e-6 m for most
# members, but 7e-5 m and 68 Pa for one (9 rad/s) whose run crosses a threshold (a surface flag,
# the negative-pressure clamp) a step earlier or later: round-off amplified by a switch, not a
# different program, which is why the check runs in float64.
ATOL_M, ATOL_PA = 1e-10, 1e-5


def tiny_case():
    return casefile.apply_sets(cases.get("parametric-2d"), TINY)


def assert_same_probes(case, probes_a, probes_b):
    kinds = {p.name: p.kind for p in case.probes}
    for name, a in probes_a.items():
        tol = ATOL_PA if kinds[name] == "pressure" else ATOL_M
        np.testing.assert_allclose(a, probes_b[name], atol=tol, rtol=0, err_msg=name)


@pytest.fixture(scope="module")
def batch():
    c = tiny_case()
    return c, sweep.run(c, {"motion.heave_omega": OMEGAS}, t_end=T_END, sharding=None, batch_size=4)


def test_a_batch_of_four_equals_four_separate_runs(batch):
    c, r = batch
    assert list(r.status) == [OK] * 4 and list(r.batch.steps) == [200] * 4
    for m, omega in enumerate(OMEGAS):
        single = c.override({"motion.heave_omega": omega}).run(T_END)
        assert single.ok
        assert_same_probes(c, single.probes, {k: v[m] for k, v in r.batch.probes.items()})
        # the coarse space it ended with was formed at the member's own last rebuild, not at
        # another member's (a batch forms it only when some member needs it, for those that do)
        for name, alone in single.state.coarse._asdict().items():
            assert np.array_equal(np.asarray(alone), np.asarray(getattr(r.batch.state.coarse, name)[m])), (m, name)
    # the members did respond differently: the batch is not one run copied four times
    assert np.ptp([r.batch.probes["side"][m][-1] for m in range(4)]) > 1e-4


def test_on_a_cpu_the_default_runs_members_one_at_a_time_and_equals_the_batch(batch):
    """The default batch size on a CPU is 1 (measured faster there, benchmarks/results/
    sweep_cost.md): each member then runs the single-member program, equal to the vmapped batch."""
    c, r = batch
    scene, model, _ = c.build_parts()
    assert sweep.default_batch_size(scene, model.solver, 4) == 1
    one = sweep.run(c, {"motion.heave_omega": OMEGAS[:2]}, t_end=T_END, sharding=None)
    assert list(one.status) == [OK] * 2
    for m in range(2):
        assert_same_probes(c, {k: v[m] for k, v in r.batch.probes.items()},
                           {k: v[m] for k, v in one.batch.probes.items()})


def test_a_member_with_an_absurd_amplitude_fails_alone(batch):
    c, r = batch
    # kappa_v = 5 at 10 rad/s: the tank accelerates at 5 g and throws the water out
    absurd = 5 * 9.81 / OMEGAS[3] ** 2
    amps = [c.motion.heave_amplitude] * 3 + [absurd]
    bad = sweep.run(c, {"motion.heave_omega": OMEGAS, "motion.heave_amplitude": amps}, t_end=T_END, sharding=None,
                    batch_size=4)
    assert list(bad.status[:3]) == [OK] * 3
    assert bad.status[3] in (COURANT, ESCAPED, NONFINITE)
    assert "stopped at step" in bad.message[3] and "the last good state is t =" in bad.message[3]
    assert bad.batch.steps[3] < 200 and bad.summary["last_good_time"][3] < T_END
    # the others are complete and equal to the batch without the absurd member
    assert list(bad.batch.steps[:3]) == [200] * 3
    for m in range(3):
        assert_same_probes(c, {k: v[m] for k, v in r.batch.probes.items()},
                           {k: v[m] for k, v in bad.batch.probes.items()})


def test_members_are_checked_before_compiling():
    c = tiny_case()  # checked as plain data: no scene or model is built
    with pytest.raises(ValueError, match="'scene.l0' cannot vary within one compiled batch"):
        sweep.members(c, {"scene.l0": [0.05, 0.04]})
    with pytest.raises(ValueError, match=r"sweep member 1: motion.heave_amplitude: -0.01 must be a number >= 0"):
        sweep.members(c, {"motion.heave_amplitude": [0.01, -0.01]})
    with pytest.raises(ValueError, match="different lengths"):
        sweep.members(c, {"motion.heave_omega": [7.0, 8.0], "motion.heave_amplitude": [0.01]})
    still = casefile.apply_sets(cases.get("still-water-2d"), TINY)
    with pytest.raises(ValueError, match="the case has no heave"):
        sweep.members(still, {"motion.heave_amplitude": [0.01, 0.02], "motion.heave_omega": [8.0, 8.0]})


def test_sharded_over_two_host_devices_equals_unsharded(tmp_path):
    script = textwrap.dedent(f"""
        import numpy as np, jax
        from jaxmps import casefile, cases, sweep
        assert jax.device_count() == 2, jax.devices()
        c = casefile.apply_sets(cases.get("parametric-2d"), {TINY!r})
        changes = {{"motion.heave_omega": {OMEGAS!r}}}
        sharding = sweep.default_sharding(4)
        assert sharding is not None
        a = sweep.run(c, changes, t_end=0.5, sharding=sharding, batch_size=4)
        assert len(a.batch.state.position.sharding.device_set) == 2  # it was spread over both
        b = sweep.run(c, changes, t_end=0.5, sharding=None, batch_size=4)
        worst = max(float(np.max(np.abs(np.asarray(a.batch.probes[k][m]) - np.asarray(b.batch.probes[k][m]))))
                    for k in a.batch.probes if k != "wall-pressure" for m in range(4))
        print("WORST", worst, a.status.tolist(), b.status.tolist())
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("WORST")]
    assert line, r.stdout + r.stderr
    worst = float(line[0].split()[1])
    assert worst <= ATOL_M, line[0]
    assert "[0, 0, 0, 0] [0, 0, 0, 0]" in line[0]


def test_the_sweep_command_writes_its_file_and_plots(tmp_path):
    args = [sys.executable, "-m", "jaxmps", "sweep", "parametric-2d", "--omega", "1.9:2.1:2", "--kappa", "0.3",
            "-o", "out", "--quiet", "--set", "time.t_end=0.5"]
    for s in TINY:
        args += ["--set", s]
    r = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "out/sweep.h5") as f:
        w = f["members/motion.heave_omega"][:]
        assert len(w) == 2 and f["probes/side"].shape == (2, 100) and list(f["status"][:]) == [0, 0]
        np.testing.assert_allclose(f["members/kappa_v"][:], 0.3)
        np.testing.assert_allclose(f["members/motion.heave_amplitude"][:] * w**2 / 9.81, 0.3, rtol=1e-12)
        assert f["summary/max_wall_elevation"].shape == (2,)
    for png in ("sweep_wall_elevation.png", "sweep_stability.png"):
        assert (tmp_path / "out" / png).stat().st_size > 1000
    info = subprocess.run([sys.executable, "-m", "jaxmps", "info", "out/sweep.h5"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert info.returncode == 0 and "sweep of case 'parametric-2d', 2 members" in info.stdout, info.stderr
    bad = subprocess.run([sys.executable, "-m", "jaxmps", "sweep", "still-water-2d", "--omega", "1:2:3"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "the case has no heave" in bad.stderr


def test_a_sweep_in_batches_resumes_and_equals_one_batch(tmp_path):
    """Five members in batches of 2 (2 + 2 + 1) write one sweep.h5 equal to the same sweep in
    one batch; a sweep interrupted after its first batch and resumed equals it too (the CLI's
    batches run from the file's own batch size; a finished batch is not run again)."""
    base = [sys.executable, "-m", "jaxmps", "sweep", "parametric-2d", "--omega", "1.8:2.2:5", "--kappa", "0.3",
            "--quiet", "--set", "time.t_end=0.3"]
    for s in TINY:
        base += ["--set", s]

    def sweep(out, *extra, env=None):
        return subprocess.run([*base, "-o", out, *extra], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                              env=env)

    for out, extra in (("one", ["--batch-size", "5"]), ("batches", ["--batch-size", "2"])):
        r = sweep(out, *extra)
        assert r.returncode == 0, r.stderr
    # interrupted: the first batch completes, the process is stopped before the second (SIGINT at
    # the first chunk of batch 2, through the progress callback's interrupt check)
    code = ("import signal, os, sys\n"
            "import jaxmps.io as io\n"
            "orig = io.SweepWriter.batch_done\n"
            "def once(self, members, batch):\n"
            "    orig(self, members, batch)\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n"
            "io.SweepWriter.batch_done = once\n"
            "from jaxmps.cli import main\n"
            f"sys.exit(main({[*base[3:], '-o', 'cut', '--batch-size', '2']!r}))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 1 and "--resume" in r.stderr, r.stderr
    with h5py.File(tmp_path / "cut/sweep.h5") as f:
        assert list(f["status"][:2]) == [0, 0] and list(f["status"][2:]) == [-2] * 3
    r = sweep("cut", "--resume")
    assert r.returncode == 0 and "batches of 2" in r.stdout, r.stderr
    with h5py.File(tmp_path / "one/sweep.h5") as a:
        for other in ("batches", "cut"):
            with h5py.File(tmp_path / other / "sweep.h5") as b:
                assert list(b["status"][:]) == [0] * 5 and list(b["steps"][:]) == list(a["steps"][:])
                for name in ("probes/side", "probes/wall-max", "diagnostics/cg_iterations", "summary/growth_rate"):
                    np.testing.assert_allclose(b[name][:], a[name][:], rtol=0, atol=ATOL_M, err_msg=f"{other} {name}")
    bad = sweep("cut", "--resume", "--set", "solver.method.gamma=0.02")
    assert bad.returncode == 2 and "another case or other settings" in bad.stderr


def _free_port():
    import socket
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def test_a_sweep_over_two_processes_equals_one_process(tmp_path):
    """The same sweep spread over two JAX processes on localhost (jax.distributed, CPU
    collectives), batches dealt round-robin, writes one sweep.h5 equal to a single process's
    (float64); each process wrote only its own batches, and their part files are gone."""
    base = [sys.executable, "-m", "jaxmps", "sweep", "parametric-2d", "--omega", "1.8:2.2:3", "--kappa", "0.3",
            "--quiet", "--set", "time.t_end=0.2", "--batch-size", "1"]
    for s in TINY:
        base += ["--set", s]
    one = subprocess.run([*base, "-o", "one"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert one.returncode == 0, one.stderr
    coordinator = f"localhost:{_free_port()}"
    procs = [subprocess.Popen([*base, "-o", "two", "--processes", "2", "--process-id", str(k), "--coordinator",
                               coordinator], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    assert "process 1 of 2" in outs[1][0] and "3 completed" in outs[0][0]
    assert sorted(x.name for x in (tmp_path / "two").glob("*.h5")) == ["sweep.h5"]
    with h5py.File(tmp_path / "one/sweep.h5") as a, h5py.File(tmp_path / "two/sweep.h5") as b:
        assert list(b["status"][:]) == [0] * 3 and list(b["steps"][:]) == list(a["steps"][:])
        for name in ("probes/side", "probes/wall-max", "diagnostics/cg_iterations", "summary/growth_rate"):
            np.testing.assert_allclose(b[name][:], a[name][:], rtol=0, atol=ATOL_M, err_msg=name)
    bad = subprocess.run([*base, "-o", "bad", "--processes", "2", "--process-id", "2"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--process-id: 2 must be an integer in [0, 1]" in bad.stderr
    bad = subprocess.run([*base, "-o", "bad", "--processes", "2"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "--coordinator: None must be HOST:PORT" in bad.stderr
