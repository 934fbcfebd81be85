"""Run output: `run.h5`, written per chunk and flushed, and `run.xdmf` beside it, so a killed
run keeps every completed chunk and ParaView opens it as a time series of points. Layout in
docs/output.md:

/config            attrs: case (the resolved case as TOML), versions, units, velocity frame
/kind              (N,) 0 fluid, 1 wall, 2 ghost
/diagnostics/<n>   (T,) per accepted step; /diagnostics/time (T,)
/probes/time (T,), /probes/<name> (T,)
/frames/time (F,), /frames/position (F, N, D), velocity (F, N, D), pressure (F, N), surface (F, N)
/restart           the last completed chunk's full state and neighbour list (for --resume)
root attrs         status_code, status_message
"""
from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

INTERRUPTED = -1
RUNNING = -2


def case_text(case) -> str:
    """The resolved case as TOML text (`jaxmps.casefile.loads` reads it back)."""
    from .casefile import dumps
    return dumps(case)


def write_config(f, case, units: str = "SI: m, s, kg, Pa", terms: dict | None = None):
    """The /config group every output file starts with: the case as TOML and what reads it;
    `terms` (Model.terms): what the run compiled in, as attributes compiled_<name>."""
    import jax

    from . import __version__
    cfg = f.create_group("config")
    cfg.attrs["case"] = case_text(case)
    cfg.attrs["jax_version"] = jax.__version__
    cfg.attrs["jaxmps_version"] = __version__
    cfg.attrs["precision"] = case.solver.precision
    cfg.attrs["units"] = units
    cfg.attrs["velocity_frame"] = "velocities are relative to the tank"
    for name, value in (terms or {}).items():
        cfg.attrs[f"compiled_{name}"] = value


def read_case(f):
    """The case stored in an open run file."""
    from .casefile import loads
    return loads(f["config"].attrs["case"], "run file /config")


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
        self.f.flush()
        write_xdmf(self.f, self.xdmf_path)

    def checkpoint(self, state, neighbors):
        """The full state (native precision) and the neighbour list after a completed chunk:
        with both, a resumed run repeats the uninterrupted one bit for bit."""
        if "restart" in self.f:
            del self.f["restart"]
        g = self.f.create_group("restart")
        for name in ("position", "velocity", "pressure", "surface", "time", "step", "escaped"):
            g.create_dataset(name, data=np.asarray(getattr(state, name)))
        from .neighbors import snapshot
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
        if not path.is_file():
            raise ValueError(f"--resume: {str(path)!r} does not exist; run without --resume first")
        f = h5py.File(path, "r+")
        try:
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
        except Exception:
            f.close()
            raise
        writer = cls(path, case, None, (), (), _file=f)
        writer.status(RUNNING, "running (resumed)")
        write_xdmf(f, writer.xdmf_path)
        return writer, case, restart


def _slab(path_in_file, h5name, k, shape, dtype, precision):
    """XDMF hyperslab selecting frame k of an (F, ...) dataset, as a (1, ...) array."""
    rest = shape[1:]
    start = " ".join(["%d" % k] + ["0"] * len(rest))
    stride = " ".join(["1"] * len(shape))
    count = " ".join(["1"] + [str(s) for s in rest])
    return (f'<DataItem ItemType="HyperSlab" Type="HyperSlab" Dimensions="{count}">'
            f'<DataItem Dimensions="3 {len(shape)}" Format="XML">{start} {stride} {count}</DataItem>'
            f'<DataItem Dimensions="{" ".join(str(s) for s in shape)}" NumberType="{dtype}" '
            f'Precision="{precision}" Format="HDF">{h5name}:{path_in_file}</DataItem></DataItem>')


def write_xdmf(f, xdmf_path):
    """An XDMF index of the frames in `f`: a temporal collection of one Polyvertex grid per
    frame whose arrays are hyperslabs of the HDF5 datasets. 2D positions are read as XY (z = 0).
    Checked with ParaView's XDMF reader (tests/test_cli.py)."""
    xdmf_path = Path(xdmf_path)
    h5name = Path(f.filename).name
    times = f["frames/time"][:]
    pos = f["frames/position"]
    n_frames, n, d = pos.shape
    geometry = "XYZ" if d == 3 else "XY"
    grids = []
    for k in range(n_frames):
        grids.append(
            f'<Grid Name="frame {k}" GridType="Uniform"><Time Value="{float(times[k])!r}"/>'
            f'<Topology TopologyType="Polyvertex" NodesPerElement="{n}" NumberOfElements="1"/>'
            f'<Geometry GeometryType="{geometry}">{_slab("/frames/position", h5name, k, pos.shape, "Float", 4)}'
            f'</Geometry>'
            f'<Attribute Name="velocity" AttributeType="Vector" Center="Node">'
            f'{_slab("/frames/velocity", h5name, k, pos.shape, "Float", 4)}</Attribute>'
            f'<Attribute Name="pressure" AttributeType="Scalar" Center="Node">'
            f'{_slab("/frames/pressure", h5name, k, (n_frames, n), "Float", 4)}</Attribute>'
            f'<Attribute Name="surface" AttributeType="Scalar" Center="Node">'
            f'{_slab("/frames/surface", h5name, k, (n_frames, n), "Char", 1)}</Attribute>'
            f'<Attribute Name="kind" AttributeType="Scalar" Center="Node">'
            f'<DataItem Dimensions="{n}" NumberType="Char" Precision="1" Format="HDF">{h5name}:/kind</DataItem>'
            f'</Attribute></Grid>')
    text = ('<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n<Xdmf Version="2.0">\n<Domain>\n'
            '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
            + "\n".join(grids) + "\n</Grid>\n</Domain>\n</Xdmf>\n")
    tmp = xdmf_path.with_name(xdmf_path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, xdmf_path)  # atomic: a reader never sees half a file


class SweepWriter:
    """`sweep.h5`, written per chunk and flushed (a killed sweep keeps its completed chunks):

    /config                 attrs as in run.h5 (the base case as TOML)
    /members/<field>        (B,) the varied values, e.g. /members/motion.heave_omega
    /probes/time            (T,) the common time axis
    /probes/<name>          (B, T) per-member readings; NaN after a member stopped (see /steps)
    /diagnostics/<name>     (B, T) likewise
    /steps, /status, /message, /last_good_time   (B,) per member; written at the end
    /summary/<name>         (B,) max_wall_elevation [m], response_omega [omega_1], growth_rate [1/s]
    """

    def __init__(self, path, case, values: dict, probe_names, diagnostic_names, terms=None):
        self.path = Path(path)
        self.f = h5py.File(self.path, "w")
        write_config(self.f, case, "SI: m, s, kg, Pa; response_omega in units of omega_1", terms)
        g = self.f.create_group("members")
        for k, v in values.items():
            g.create_dataset(k, data=np.asarray(v, float))
        self.size = len(next(iter(values.values())))
        b = self.size
        self._time = self.f.create_group("probes").create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8")
        self._series = {}
        for group, names in (("probes", probe_names), ("diagnostics", diagnostic_names)):
            grp = self.f.require_group(group)
            for n in names:
                self._series[(group, n)] = grp.create_dataset(n, shape=(b, 0), maxshape=(b, None), dtype="f8",
                                                              chunks=(b, 256))
        self.f.attrs["status_code"] = RUNNING
        self.f.attrs["status_message"] = "running"
        self.f.flush()

    def chunk(self, chunk):
        """A batched Chunk: (B, steps) arrays with the accepted mask; rejected steps become NaN."""
        accepted = np.asarray(chunk.accepted)
        any_step = accepted.any(axis=0)  # the steps some member took
        if not any_step.any():
            return
        times = np.asarray(chunk.time)[accepted.argmax(axis=0), np.arange(accepted.shape[1])][any_step]
        k = self._time.shape[0]
        self._time.resize(k + len(times), axis=0)
        self._time[k:] = times
        for (group, name), ds in self._series.items():
            src = chunk.probes[name] if group == "probes" else getattr(chunk.diagnostics, name)
            v = np.where(accepted, np.asarray(src, float), np.nan)[:, any_step]
            ds.resize(k + v.shape[1], axis=1)
            ds[:, k:] = v
        self.f.flush()

    def finish(self, result, code: int, message: str):
        b = self.result_arrays(result)
        for k, v in b.items():
            if k in self.f:
                del self.f[k]
            self.f.create_dataset(k, data=v)
        s = self.f.require_group("summary")
        for k, v in result.summary.items():
            if k in s:
                del s[k]
            s.create_dataset(k, data=np.asarray(v, float))
        self.f.attrs["omega_1"] = result.omega_1
        self.f.attrs["status_code"] = int(code)
        self.f.attrs["status_message"] = message
        self.f.flush()

    @staticmethod
    def result_arrays(result):
        batch = result.batch
        return {"steps": np.asarray(batch.steps), "status": np.asarray(batch.status),
                "message": np.array([m.encode() for m in batch.message]),
                "last_good_time": np.asarray(result.summary["last_good_time"], float)}

    def close(self):
        if self.f.id.valid:
            self.f.close()
