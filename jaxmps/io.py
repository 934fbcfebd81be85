"""Run output: `run.h5`, written per chunk and flushed, and `run.xdmf` beside it, so a killed
run keeps every completed chunk and ParaView opens it as a time series of points. Layout in
docs/output.md:

/config            attrs: case (the resolved case as TOML), versions, units, velocity frame
/kind              (N,) 0 fluid, 1 wall, 2 ghost
/diagnostics/<n>   (T,) per accepted step; /diagnostics/time (T,)
/probes/time (T,), /probes/<name> (T,)
/frames/time (F,), /frames/position (F, N, D), velocity (F, N, D), pressure (F, N), surface (F, N)
/xdmf              what run.xdmf reads: /xdmf/vertex (N,) and, per frame k, /xdmf/frames/<k>/*:
                   HDF5 virtual datasets (views of frame k, no copy), vectors padded to 3
/restart           the last completed chunk's full state and neighbour list (for --resume)
root attrs         status_code, status_message
"""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from . import __version__
from .casefile import dumps, loads
from .neighbors import snapshot
from .pressure import CoarseSpace
from .results import BatchResult
from .step import State
from .xdmf import write_xdmf

INTERRUPTED = -1
RUNNING = -2


def case_text(case) -> str:
    """The resolved case as TOML text (`jaxmps.casefile.loads` reads it back)."""
    return dumps(case)


def write_config(f, case, units: str = "SI: m, s, kg, Pa", terms: dict | None = None):
    """The /config group every output file starts with: the case as TOML and what reads it;
    `terms` (Model.terms): what the run compiled in, as attributes compiled_<name>."""

    cfg = f.create_group("config")
    cfg.attrs["case"] = case_text(case)
    cfg.attrs["jax_version"] = jax.__version__
    cfg.attrs["jaxmps_version"] = __version__
    cfg.attrs["precision"] = case.solver.compile.precision
    cfg.attrs["units"] = units
    cfg.attrs["velocity_frame"] = "velocities are relative to the tank"
    for name, value in (terms or {}).items():
        cfg.attrs[f"compiled_{name}"] = value


def read_case(f):
    """The case stored in an open run file."""
    return loads(f["config"].attrs["case"], "run file /config")


@contextmanager
def _closed_on_error(f):
    """Yield the open file `f`; close it if the block raises (a refused resume keeps no handle)."""
    try:
        yield f
    except Exception:
        f.close()
        raise


def _reopen(path, missing: str):
    """The file at `path` opened for appending; ValueError saying `missing` when there is none."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--resume: {str(path)!r} does not exist; {missing}")
    return h5py.File(path, "r+")


def _same_members(group, values: dict) -> bool:
    """Whether a sweep file's /members group holds exactly `values` ({field: values})."""
    return set(values) == set(group) and all(np.array_equal(np.asarray(v, float), group[k][:])
                                             for k, v in values.items())


class RunWriter:
    """Writes one run. `frame` appends a saved frame, `chunk` the per-step series, `checkpoint`
    the state to resume from; each flushes. `RunWriter.resume(path)` reopens a stopped run."""

    def __init__(self, path, case, scene, probe_names, diagnostic_names, *, terms=None, _file=None):
        self.path = Path(path)
        self.xdmf_path = self.path.with_suffix(".xdmf")
        if _file is not None:
            self.f = _file
            self._series = {(g, n): self.f[g][n] for g in ("diagnostics", "probes") for n in self.f[g]}
            self._frames = {n: self.f["frames"][n] for n in self.f["frames"]}
            return
        self.f = h5py.File(self.path, "w")
        write_config(self.f, case, terms=terms)
        self.f.create_dataset("kind", data=np.asarray(scene.kind, np.int8))
        n, d = scene.position.shape

        self._series = {}
        for group, names in (("diagnostics", ["time", *diagnostic_names]), ("probes", ["time", *probe_names])):
            g = self.f.create_group(group)
            for name in names:
                self._series[(group, name)] = g.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8")
        fr = self.f.create_group("frames")
        self._frames = {
            "time": fr.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8"),
            "position": fr.create_dataset("position", shape=(0, n, d), maxshape=(None, n, d), dtype="f4", chunks=(1, n, d)),
            "velocity": fr.create_dataset("velocity", shape=(0, n, d), maxshape=(None, n, d), dtype="f4", chunks=(1, n, d)),
            "pressure": fr.create_dataset("pressure", shape=(0, n), maxshape=(None, n), dtype="f4", chunks=(1, n)),
            "surface": fr.create_dataset("surface", shape=(0, n), maxshape=(None, n), dtype="i1", chunks=(1, n)),
        }
        self.status(RUNNING, "running")

    # ---- writing -------------------------------------------------------------------------
    @staticmethod
    def _append(ds, values):
        values = np.asarray(values)
        k = ds.shape[0]
        ds.resize(k + values.shape[0], axis=0)
        ds[k:] = values

    def chunk(self, diagnostics, probes, times):
        self._append(self._series[("diagnostics", "time")], times)
        for name, v in diagnostics._asdict().items():
            self._append(self._series[("diagnostics", name)], np.asarray(v, float))
        self._append(self._series[("probes", "time")], times)
        for name, v in probes.items():
            self._append(self._series[("probes", name)], v)
        self.f.flush()

    def frame(self, state):
        for name in ("position", "velocity", "pressure"):
            self._append(self._frames[name], np.asarray(getattr(state, name))[None])
        self._append(self._frames["surface"], np.asarray(state.surface, np.int8)[None])
        self._append(self._frames["time"], [float(state.time)])
        write_xdmf(self.f, self.xdmf_path)  # makes the new frame's views and flushes

    def checkpoint(self, state, neighbors):
        """The full state (native precision) and the neighbour list after a completed chunk:
        with both, a resumed run repeats the uninterrupted one bit for bit."""
        if "restart" in self.f:
            del self.f["restart"]
        g = self.f.create_group("restart")
        for name in ("position", "velocity", "pressure", "surface", "time", "step", "escaped"):
            g.create_dataset(name, data=np.asarray(getattr(state, name)))
        if state.coarse is not None:  # only where the solve is two-level: coarse_inverse, ...
            for name, value in state.coarse._asdict().items():
                if value is not None:
                    g.create_dataset(f"coarse_{name}", data=np.asarray(value))
        for key, value in snapshot(neighbors).items():
            g.create_dataset(f"neighbors_{key}", data=value)
        g.attrs["n_series"] = self._series[("diagnostics", "time")].shape[0]
        g.attrs["n_frames"] = self._frames["time"].shape[0]
        self.f.flush()

    def status(self, code, message):
        self.f.attrs["status_code"] = int(code)
        self.f.attrs["status_message"] = message
        self.f.flush()

    def close(self):
        if self.f.id.valid:
            self.f.close()

    # ---- resuming ------------------------------------------------------------------------
    @classmethod
    def resume(cls, path):
        """Reopen a stopped run: (writer, case, restart) with the series and frames cut back to
        the last checkpoint. Raises ValueError when there is nothing to resume."""
        path = Path(path)
        f = _reopen(path, "run without --resume first")
        with _closed_on_error(f):
            case = read_case(f)
            if "restart" not in f:
                raise ValueError(f"--resume: {str(path)!r} has no completed chunk to resume from")
            g = f["restart"]
            restart = {k: g[k][()] for k in g if not k.startswith("neighbors_")}
            restart["neighbors"] = {k[len("neighbors_"):]: g[k][()] for k in g if k.startswith("neighbors_")}
            n_series, n_frames = int(g.attrs["n_series"]), int(g.attrs["n_frames"])
            for grp in ("diagnostics", "probes"):
                for ds in f[grp].values():
                    ds.resize(n_series, axis=0)
            for ds in f["frames"].values():
                ds.resize(n_frames, axis=0)
            views = f.require_group("xdmf/frames")
            for k in [k for k in views if int(k) >= n_frames]:
                del views[k]
        writer = cls(path, case, None, (), (), _file=f)
        writer.status(RUNNING, "running (resumed)")
        write_xdmf(f, writer.xdmf_path)
        return writer, case, restart


def restart_state(restart: dict, dtype):
    """The `step.State` a run's restart point holds (`RunWriter.resume`), with the coarse space
    the next step would use (None where the solve is Jacobi alone: the step forms it then)."""
    coarse = None
    if "coarse_lower" in restart:
        coarse = CoarseSpace(*(jnp.asarray(restart[f"coarse_{k}"]) if f"coarse_{k}" in restart else None
                               for k in CoarseSpace._fields))
    escaped = restart.get("escaped", np.zeros(len(restart["position"]), bool))  # older files: none escaped
    return State(*(jnp.asarray(restart[k]) for k in ("position", "velocity", "pressure", "surface")),
                 jnp.asarray(restart["time"], dtype), jnp.asarray(restart["step"], jnp.int32), jnp.asarray(escaped),
                 coarse)


class SweepWriter:
    """`sweep.h5`, written per chunk and flushed (a killed sweep keeps its completed chunks):

    /config                 attrs as in run.h5 (the base case as TOML); attrs batch_size, dt
    /members/<field>        (B,) the varied values, e.g. /members/motion.heave_omega
    /probes/time            (T,) the common time axis: step k at (k + 1) dt, T the run's steps
    /probes/<name>          (B, T) per-member readings; NaN where a member took no such step
                            (it stopped earlier, or its batch has not run yet)
    /diagnostics/<name>     (B, T) likewise
    /steps, /status, /message, /last_good_time   (B,) per member, written as each batch ends;
                            status -2 until then
    /summary/<name>         (B,) max_wall_elevation [m], response_omega [omega_1], growth_rate [1/s]

    Members run in batches (`jaxmps.sweep.run`); `SweepWriter.resume(path)` reopens a stopped
    sweep, and `done(members)` says whether a batch finished before.
    """

    def __init__(self, path, case, values: dict, probe_names, diagnostic_names, terms=None, *, n_steps: int,
                 batch_size: int, _file=None):
        self.path = Path(path)
        if _file is not None:
            self.f = _file
        else:
            self.f = h5py.File(self.path, "w")
            write_config(self.f, case, "SI: m, s, kg, Pa; response_omega in units of omega_1", terms)
            g = self.f.create_group("members")
            for k, v in values.items():
                g.create_dataset(k, data=np.asarray(v, float))
            b = len(next(iter(values.values())))
            dt = case.time.dt
            self.f.attrs["batch_size"] = int(batch_size)
            self.f.attrs["dt"] = float(dt)
            self.f.create_group("probes").create_dataset("time", data=(np.arange(n_steps) + 1) * dt)
            for group, names in (("probes", probe_names), ("diagnostics", diagnostic_names)):
                grp = self.f.require_group(group)
                for n in names:
                    grp.create_dataset(n, shape=(b, n_steps), dtype="f8", fillvalue=np.nan,
                                       chunks=(min(b, 16), min(n_steps, 256)))
            self.f.create_dataset("steps", data=np.zeros(b, np.int64))
            self.f.create_dataset("status", data=np.full(b, RUNNING, np.int64))
            self.f.create_dataset("message", data=np.array([b"not run yet"] * b, dtype="S400"))
            self.f.create_dataset("last_good_time", data=np.zeros(b))
            self.f.attrs["status_code"] = RUNNING
            self.f.attrs["status_message"] = "running"
        self.size = self.f["steps"].shape[0]
        self.dt = float(self.f.attrs["dt"])
        self.batch_size = int(self.f.attrs["batch_size"])
        self._series = {(g, n): self.f[g][n] for g in ("probes", "diagnostics") for n in self.f[g] if n != "time"}
        self.f.flush()

    @classmethod
    def resume(cls, path, case, values: dict):
        """Reopen a stopped sweep of the same case and members (its batch size is the writer's
        `batch_size`); ValueError when the file holds another case or other members."""
        path = Path(path)
        f = _reopen(path, "run the sweep without --resume first")
        with _closed_on_error(f):
            stored = read_case(f)
            if case_text(stored) != case_text(case):
                raise ValueError(f"--resume: {str(path)!r} holds another case or other settings; resume with the "
                                 "same case, --set options and members")
            if not _same_members(f["members"], values):
                raise ValueError(f"--resume: {str(path)!r} holds other members; resume with the same --omega, "
                                 "--amplitude or --kappa")
        writer = cls(path, None, values, (), (), n_steps=0, batch_size=0, _file=f)
        f.attrs["status_code"] = RUNNING
        f.attrs["status_message"] = "running (resumed)"
        return writer

    def done(self, members: slice) -> bool:
        """Whether every member of this batch finished (in an earlier, interrupted run)."""
        return bool(np.all(self.f["status"][members] != RUNNING))

    def chunk(self, chunk):
        """A batch's Chunk: (b, steps) arrays with the accepted mask; written at their steps' columns."""
        rows = chunk.members or slice(0, self.size)
        accepted = np.asarray(chunk.accepted)
        if not accepted.any():
            return
        cols = np.rint(np.asarray(chunk.time, float) / self.dt).astype(int) - 1  # (b, steps)
        n_cols = self.f["probes/time"].shape[0]
        ok = accepted & (cols >= 0) & (cols < n_cols)
        lo, hi = int(cols[ok].min()), int(cols[ok].max()) + 1
        for (group, name), ds in self._series.items():
            src = chunk.probes[name] if group == "probes" else getattr(chunk.diagnostics, name)
            block = ds[rows, lo:hi]
            v = np.asarray(src, float)
            for m in range(accepted.shape[0]):
                sel = ok[m]
                block[m, cols[m, sel] - lo] = v[m, sel]
            ds[rows, lo:hi] = block
        self.f.flush()

    def batch_done(self, members: slice, batch):
        """Per-member outcome of a finished batch (a BatchResult of just these members)."""
        self.f["steps"][members] = np.asarray(batch.steps)
        self.f["status"][members] = np.asarray(batch.status)
        self.f["message"][members] = np.array([m.encode()[:400] for m in batch.message], dtype="S400")
        self.f["last_good_time"][members] = np.array([t[-1] if len(t) else 0.0 for t in batch.time])
        self.f.flush()

    def batch_result(self):
        """Every member's record as a BatchResult (no state), read back from the file: what the
        summary of a resumed sweep is computed from."""
        steps = self.f["steps"][:]
        t = self.f["probes/time"][:]
        series = {(g, n): ds[:] for (g, n), ds in self._series.items()}
        probes = {n: [v[m, :steps[m]] for m in range(self.size)] for (g, n), v in series.items() if g == "probes"}
        diags = [{n: v[m, :steps[m]] for (g, n), v in series.items() if g == "diagnostics"} for m in range(self.size)]
        return BatchResult(None, diags, [t[:k] for k in steps], self.f["status"][:],
                           [m.decode() for m in self.f["message"][:]], 0, 0.0, probes, steps)

    def gather(self, path):
        """Copy the finished members of another file of this sweep (a process's part) into this
        one."""
        with h5py.File(path, "r") as g:
            if not _same_members(g["members"], {k: v[:] for k, v in self.f["members"].items()}):
                raise ValueError(f"{str(path)!r} is a part of another sweep (other members)")
            rows = np.flatnonzero(g["status"][:] != RUNNING)
            if not len(rows):
                return
            for (group, name), ds in self._series.items():
                ds[rows, :] = g[group][name][rows, :]
            for k in ("steps", "status", "message", "last_good_time"):
                self.f[k][rows] = g[k][rows]
        self.f.flush()

    def finish(self, summary: dict, omega_1: float, code: int, message: str):
        s = self.f.require_group("summary")
        for k, v in summary.items():
            if k in s:
                del s[k]
            s.create_dataset(k, data=np.asarray(v, float))
        self.f.attrs["omega_1"] = omega_1
        self.f.attrs["status_code"] = int(code)
        self.f.attrs["status_message"] = message
        self.f.flush()

    def close(self):
        if self.f.id.valid:
            self.f.close()
