"""Run output: one HDF5 file, written per chunk and flushed, so a killed run keeps every
completed chunk. Layout (see docs/output.md):

/config            attrs: case (TOML-like text), versions, units, velocity frame
/kind              (N,) 0 fluid, 1 wall, 2 ghost
/diagnostics/<n>   (T,) per accepted step; /diagnostics/time (T,)
/probes/time (T,), /probes/<name> (T,)
/frames/time (F,), /frames/position (F, N, D), velocity (F, N, D), pressure (F, N), surface (F, N)
/status            attrs: code, message
"""
from __future__ import annotations

import dataclasses
import json

import h5py
import numpy as np


def case_text(case) -> str:
    """The resolved case as JSON text (stable, readable, round-trips through json.loads)."""
    def plain(x):
        if dataclasses.is_dataclass(x):
            return {f.name: plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
        if isinstance(x, (tuple, list)):
            return [plain(v) for v in x]
        return x
    return json.dumps(plain(case), indent=2)


class RunWriter:
    def __init__(self, path, case, scene, probe_names, diagnostic_names):
        import jax
        self.f = h5py.File(path, "w")
        cfg = self.f.create_group("config")
        cfg.attrs["case"] = case_text(case)
        cfg.attrs["jax_version"] = jax.__version__
        from . import __version__
        cfg.attrs["jaxmps_version"] = __version__
        cfg.attrs["units"] = "SI: m, s, kg, Pa"
        cfg.attrs["velocity_frame"] = "velocities are relative to the tank"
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
        self.status(0, "running")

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

    def status(self, code, message):
        self.f.attrs["status_code"] = int(code)
        self.f.attrs["status_message"] = message
        self.f.flush()

    def close(self):
        if self.f.id.valid:
            self.f.close()
