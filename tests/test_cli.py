"""The command line as a user meets it, run as a subprocess on a tiny case: exit codes, the HDF5
layout, --set in /config, an interrupt that keeps every completed chunk, a bit-identical
--resume, bad input before any compile, and the XDMF read by ParaView's own reader."""
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from jaxmps import casefile

JAXMPS = [sys.executable, "-m", "jaxmps"]
# 80 fluid particles, 5 ms steps, 10-step chunks: each run is mostly the compile (about 8 s)
# the two-level solve forced (the tank is only 20 spacings wide), so that a resumed run must carry
# the coarse space its uninterrupted twin kept between rebuilds (step.State.coarse)
TINY = ["--set", "scene.l0=0.05", "--set", "time.dt=0.005", "--set", "time.chunk_steps=10",
        "--set", 'solver.pressure.preconditioner="two-level"']


def cli(*args, cwd, timeout=300):
    return subprocess.run([*JAXMPS, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def tiny_case(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    r = cli("show-case", "still-water-2d", *TINY, "--set", "time.t_end=1.5", "--set", "output.frame_every=50", cwd=d)
    assert r.returncode == 0, r.stderr
    (d / "tiny.toml").write_text(r.stdout)
    return d


@pytest.fixture(scope="module")
def full_run(tiny_case):
    r = cli("run", "tiny.toml", "-o", "full", "--quiet", cwd=tiny_case)
    return tiny_case, r


def test_help_answers_without_importing_jax():
    t0 = time.perf_counter()
    r = subprocess.run([*JAXMPS, "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "show-case" in r.stdout
    r = subprocess.run([sys.executable, "-c", "import sys, jaxmps.cli, jaxmps.casefile; "
                        "print('jax' in sys.modules, 'jax_md' in sys.modules)"], capture_output=True, text=True)
    assert r.stdout.split() == ["False", "False"], r.stdout + r.stderr
    assert time.perf_counter() - t0 < 30  # generous: two interpreter starts on a loaded machine


def test_run_writes_the_documented_layout(full_run):
    d, r = full_run
    assert r.returncode == 0, r.stderr
    assert "results: full/run.h5" in r.stdout
    with h5py.File(d / "full/run.h5") as f:
        case = casefile.loads(f["config"].attrs["case"])
        assert case.scene.l0 == 0.05 and case.time.dt == 0.005  # the --set values reached /config
        assert f["config"].attrs["velocity_frame"] == "velocities are relative to the tank"
        # what was compiled in: still water has walls and ghosts, no motion, no surface tension
        cfg = f["config"].attrs
        assert cfg["compiled_dimension"] == 2 and cfg["compiled_ghost_layers"] and cfg["compiled_wall_particles"]
        assert not cfg["compiled_surface_tension"] and not cfg["compiled_tank_motion"] and not cfg["compiled_heave"]
        n, t = len(f["kind"]), len(f["probes/time"])
        assert t == 300 and len(f["diagnostics/time"]) == t
        assert all(f["probes"][p.name].shape == (t,) for p in case.probes)
        frames = len(f["frames/time"])
        assert frames == 1 + 300 // 50  # the start and every 50 steps
        assert f["frames/position"].shape == (frames, n, 2) and f["frames/velocity"].shape == (frames, n, 2)
        assert f["frames/pressure"].shape == (frames, n) and f["frames/surface"].shape == (frames, n)
        assert set(np.unique(f["kind"][:])) == {0, 1, 2}
        assert f.attrs["status_code"] == 0
    for png in ("snapshots.png", "probes.png", "diagnostics.png"):
        assert (d / "full" / png).stat().st_size > 1000
    info = cli("info", "full/run.h5", cwd=d)
    assert info.returncode == 0 and "steps: 300 of 300" in info.stdout and "frames: 7" in info.stdout


def _frames_in(xdmf: Path) -> int:
    try:
        return xdmf.read_text().count('<Grid Name="frame')
    except FileNotFoundError:
        return 0


def test_interrupt_keeps_completed_chunks_and_resume_is_bit_identical(full_run):
    d, r = full_run
    assert r.returncode == 0, r.stderr
    shutil.rmtree(d / "cut", ignore_errors=True)
    # frames every chunk here, so the XDMF (rewritten atomically per frame) shows progress
    p = subprocess.Popen([*JAXMPS, "run", "tiny.toml", "-o", "cut", "--quiet", "--set", "output.frame_every=10"],
                         cwd=d, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while _frames_in(d / "cut/run.xdmf") < 4 and p.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    # the command to continue names the same case, --set included (a resume refuses any other)
    assert "interrupted" in err and "continue with: jaxmps run tiny.toml --set output.frame_every=10 -o cut --resume" in err
    with h5py.File(d / "cut/run.h5") as f:  # readable, consistent, short of the end
        steps = len(f["diagnostics/time"])
        assert 30 <= steps < 300 and steps % 10 == 0
        assert len(f["probes/time"]) == steps and f["restart/step"][()] == steps
        assert f.attrs["status_code"] == -1
    r2 = cli("run", "tiny.toml", "-o", "cut", "--resume", "--quiet", "--set", "output.frame_every=10", cwd=d)
    assert r2.returncode == 0, r2.stderr
    with h5py.File(d / "full/run.h5") as a, h5py.File(d / "cut/run.h5") as b:
        for k in ("probes/time", "probes/bottom-centre", "probes/centre", "diagnostics/cg_iterations",
                  "diagnostics/cg_residual", "restart/position", "restart/velocity", "restart/pressure",
                  "restart/coarse_inverse", "restart/coarse_lower", "restart/coarse_aggregate", "restart/coarse_cells",
                  "restart/coarse_coupling"):
            assert np.array_equal(a[k][()], b[k][()]), k  # bit for bit (same machine, same build)
        assert b.attrs["status_code"] == 0
        # the frames cut back on resume took their ParaView views along; the index names each once
        frames = len(b["frames/time"])
        assert sorted(int(k) for k in b["xdmf/frames"]) == list(range(frames))
    assert _frames_in(d / "cut/run.xdmf") == frames


def test_resume_refuses_a_changed_case(full_run):
    d, _ = full_run
    r = cli("run", "tiny.toml", "-o", "full", "--resume", "--set", "solver.method.gamma=0.02", cwd=d)
    assert r.returncode == 2 and "only time.t_end may change on resume" in r.stderr


@pytest.mark.parametrize("args, message", [
    (["run", "still-water-2d", "--set", "scene.l0=0"], "scene.l0: 0.0 must be a positive length"),
    (["run", "still-water-2d", "--set", "scene.l0=-0.02"], "scene.l0: -0.02 must be a positive length"),
    (["run", "still-water-2d", "--set", "time.dt=0.01"], "time.dt: 0.01 s is too large"),
    (["run", "still-water-2d", "--set", "scene.depth=0.5"], "scene.depth: 0.5 m must be in (0, tank height 0.4 m]"),
    (["run", "dam-break-2d", "--set", "scene.blocks=[[[0.0, 0.0], [0.25, 0.7]]]"], "scene.blocks[0]"),
    (["run", "still-water-2d", "--set", "scene.colour=1"], "scene.colour: unknown key"),
    (["run", "still-water-2d", "--set", "time.chunk_steps=ten"], "time.chunk_steps: 'ten' must be an integer"),
    (["run", "missing.toml"], "case file: 'missing.toml' does not exist"),
    (["run", "still-watr-2d"], "did you mean 'still-water-2d'?"),
    (["run", "still-water-2d", "-o", "nowhere", "--resume"], "--resume:"),
    (["info", "nowhere.h5"], "does not exist"),
    (["fit", "drop-coarse-2d", "--data", "missing.csv", "--param", "surface_tension=0.1"], "is not a file"),
    (["fit", "drop-coarse-2d", "--data", "missing.csv", "--param", "sigma=0.1"], "--param: 'sigma=0.1'"),
    (["fit", "drop-coarse-2d", "--data", "missing.csv", "--param", "surface_tension=0.1", "--window", "2:1"],
     "--window"),
    (["fit", "drop-coarse-2d", "--data", "missing.csv", "--param", "surface_tension=0.1", "--continuation", "0.5,0.3"],
     "continuation = (0.5, 0.3) must be fractions of the window, increasing"),
    (["fit", "drop-coarse-2d", "--data", "missing.csv", "--param", "surface_tension=0.1", "--continuation", "half"],
     "--continuation: 'half'"),
])
def test_bad_input_exits_2_with_one_line_before_any_compile(tmp_path, args, message):
    t0 = time.perf_counter()
    r = cli(*args, cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert time.perf_counter() - t0 < 20  # no compile happened (a compile alone takes longer here)


def test_info_and_plot_of_a_file_being_written_or_not_hdf5_say_so(tmp_path):
    (tmp_path / "text.h5").write_text("not hdf5")
    for command in ("info", "plot"):
        r = cli(command, "text.h5", cwd=tmp_path)
        assert r.returncode == 2 and "is not an HDF5 run or sweep file" in r.stderr, r.stderr
    with h5py.File(tmp_path / "open.h5", "w"):  # held open for writing, as a run holds its file
        for command in ("info", "plot"):
            r = cli(command, "open.h5", cwd=tmp_path)
            assert r.returncode == 2 and "is open for writing (a run or sweep still going?)" in r.stderr, r.stderr


def test_a_probe_outside_the_tank_is_refused(tmp_path):
    (tmp_path / "p.toml").write_text('[[probes]]\nname = "far"\nkind = "wave"\nposition = [1.5]\n')
    r = cli("run", "p.toml", cwd=tmp_path)
    assert r.returncode == 2 and "probes.position: [1.5] (probe 'far') is outside the tank" in r.stderr


PV_READ = """
import sys
import numpy as np
from paraview.simple import OpenDataFile, XDMFReader
from paraview import servermanager as sm
from vtkmodules.util.numpy_support import vtk_to_numpy
path, how, out = sys.argv[1:4]
r = OpenDataFile(path) if how == "open" else XDMFReader(FileNames=[path])
tv = r.TimestepValues
times = list(tv) if hasattr(tv, "__len__") else [tv]
saved = {"reader": np.array(r.GetXMLName()), "times": np.array(times)}
for k, t in enumerate(times):
    r.UpdatePipeline(t)
    d = sm.Fetch(r)
    pd = d.GetPointData()
    saved[f"{k}/points"] = vtk_to_numpy(d.GetPoints().GetData()).copy()  # a view would dangle
    for i in range(pd.GetNumberOfArrays()):
        saved[f"{k}/{pd.GetArrayName(i)}"] = vtk_to_numpy(pd.GetArray(i)).copy()
np.savez(out, **saved)
print("READ", len(times))
"""


def paraview_read(tmp_path, xdmf: Path, how: str) -> dict:
    """Every frame of `xdmf` as ParaView reads it: `how` = "open" lets ParaView pick the reader
    (what File > Open does), "xdmf" asks for the older XDMF reader by name."""
    script, out = tmp_path / "pv_read.py", tmp_path / f"pv_{how}.npz"
    script.write_text(PV_READ)
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    pv = subprocess.run(["pvpython", str(script), str(xdmf.resolve()), how, str(out)], capture_output=True,
                        text=True, timeout=300, env=env)
    assert pv.returncode == 0 and "READ" in pv.stdout, (pv.returncode, pv.stdout[-2000:], pv.stderr[-2000:])
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def check_paraview_matches_hdf5(read: dict, h5path: Path):
    with h5py.File(h5path) as f:
        times, kind = f["frames/time"][:], f["kind"][:]
        assert np.allclose(read["times"], times, rtol=0, atol=1e-6)  # every frame, float32 times
        n, d = len(kind), f["frames/position"].shape[2]
        for k in range(len(times)):
            pts = read[f"{k}/points"]
            assert pts.shape == (n, 3)
            # geometry XYZ; a 2D run is the z = 0 plane; vectors have three components
            assert np.array_equal(pts[:, :d], f["frames/position"][k])
            assert np.array_equal(read[f"{k}/velocity"][:, :d], f["frames/velocity"][k])
            if d == 2:
                assert not pts[:, 2].any() and not read[f"{k}/velocity"][:, 2].any()
            assert np.array_equal(read[f"{k}/pressure"].ravel(), f["frames/pressure"][k])
            assert np.array_equal(read[f"{k}/surface"].ravel(), f["frames/surface"][k])
            assert np.array_equal(read[f"{k}/kind"].ravel(), kind)


@pytest.mark.skipif(shutil.which("pvpython") is None, reason="ParaView's pvpython is not installed")
@pytest.mark.parametrize("how, reader", [("open", "Xdmf3ReaderS"), ("xdmf", "XdmfReader")])
def test_paraview_reads_the_2d_run_with_either_reader(full_run, tmp_path, how, reader):
    d, r = full_run
    assert r.returncode == 0, r.stderr
    read = paraview_read(tmp_path, d / "full/run.xdmf", how)
    assert str(read["reader"]) == reader
    assert sorted(k.split("/")[1] for k in read if k.startswith("0/")) == ["kind", "points", "pressure",
                                                                           "surface", "velocity"]
    check_paraview_matches_hdf5(read, d / "full/run.h5")


@pytest.mark.skipif(shutil.which("pvpython") is None, reason="ParaView's pvpython is not installed")
def test_paraview_reads_a_3d_run_file_with_either_reader(tmp_path):
    """A 3D run file from the writer itself (frames of a 3D scene with made-up values, so that
    every array differs from frame to frame), read both ways."""
    from jaxmps import cases
    from jaxmps.io import RunWriter
    from jaxmps.step import State
    case = cases.get("still-water-3d").override({"scene.l0": 0.05})
    scene = case.build_scene()
    n = scene.n_particles
    rng = np.random.default_rng(0)

    def state(k):
        return State(scene.position + 0.001 * k, rng.normal(size=(n, 3)), rng.normal(size=n) * 1e3,
                     rng.random(n) < 0.3, np.float32(0.1 * k), k, np.zeros(n, bool))

    w = RunWriter(tmp_path / "run.h5", case, scene, [], [])
    for k in range(3):
        w.frame(state(k))
    w.close()
    for how in ("open", "xdmf"):
        check_paraview_matches_hdf5(paraview_read(tmp_path, tmp_path / "run.xdmf", how), tmp_path / "run.h5")


def test_fit_writes_history_fitted_case_and_plot(tmp_path):
    """`jaxmps fit` on the twin scene: data from a run of the case itself, two iterations."""
    r = cli("run", "drop-coarse-2d", "-o", "truth", "--quiet", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = cli("fit", "drop-coarse-2d", "--data", "truth/run.h5", "--param", "surface_tension=0.1",
            "--iterations", "2", "-o", "fit", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "drop-coarse-2d fit:" in r.stderr  # the progress bar over iterations
    assert "note: the window's 40 steps" in r.stdout  # the gradient horizon, said before compiling
    assert re.search(r"surface_tension = 0\.0\d+ \+- [0-9.e-]+ N/m \(start 0\.1\)", r.stdout), r.stdout
    for name in ("fit.h5", "fitted.toml", "fit.png"):
        assert (tmp_path / "fit" / name).is_file(), name
    import h5py
    with h5py.File(tmp_path / "fit/fit.h5") as f:
        assert len(f["history/loss"]) == 2 and f["history/loss"][1] < f["history/loss"][0]
        assert f["uncertainty/fluid.surface_tension"][()] > 0
    r = cli("fit", "drop-coarse-2d", "--data", "truth/run.h5", "--param", "heave_omega=8", cwd=tmp_path)
    assert r.returncode == 2 and "has no heave" in r.stderr
    # reverse mode that cannot fit in the memory given: one line, exit 2, before any compile
    r = cli("fit", "drop-coarse-2d", "--data", "truth/run.h5", "--param", "surface_tension=0.1", "--method", "adam",
            "--memory-limit", "1MB", cwd=tmp_path)
    assert r.returncode == 2 and "the gradient over 40 steps needs about" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
