"""What a run or sweep file holds, in lines (`jaxmps info`): case, status, particles, steps,
diagnostics, probes, whether it can be resumed."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from .io import read_case


def describe(path) -> list[str]:
    """The summary of run.h5 or sweep.h5 at `path`, one line each (the file must exist)."""
    path = Path(path)
    out = []
    with h5py.File(path, "r") as f:
        case = read_case(f)
        if "members" in f:  # a sweep file
            members = {k: f["members"][k][:] for k in f["members"]}
            b = len(next(iter(members.values())))
            out.append(f"{path}: sweep of case {case.name!r}, {b} members over {', '.join(members)}")
            out.append(f"  status: {f.attrs.get('status_message', '?')} (code {f.attrs.get('status_code', '?')})")
            steps = f["steps"][:] if "steps" in f else np.array([len(f["probes/time"])])
            batch = f" in batches of {int(f.attrs['batch_size'])}" if "batch_size" in f.attrs else ""
            out.append(f"  steps recorded: {int(steps.min())}-{int(steps.max())} of {case.n_steps()} per member{batch}")
            if "status" in f:
                for m in range(b):
                    values = ", ".join(f"{k} = {v[m]:.4g}" for k, v in members.items())
                    out.append(f"  member {m}: {values}: {f['message'][m].decode()}")
            return out
        kind = f["kind"][:]
        t = f["diagnostics/time"][:]
        ft = f["frames/time"][:]
        out.append(f"{path}: case {case.name!r} ({case.scene.dimension}D {case.scene.type}, l0 = {case.scene.l0} m, "
              f"dt = {case.time.dt} s, {case.solver.compile.precision})")
        out.append(f"  status: {f.attrs.get('status_message', '?')} (code {f.attrs.get('status_code', '?')})")
        walls = f["config"].attrs.get("compiled_walls", "")
        walls = f"; walls: {walls.decode() if isinstance(walls, bytes) else walls}" if walls else ""
        out.append(f"  particles: {len(kind)} ({(kind == 0).sum()} fluid, {(kind == 1).sum()} wall, "
                   f"{(kind == 2).sum()} ghost{walls})")
        span = f"t = {t[0]:.6g} .. {t[-1]:.6g} s" if len(t) else "none"
        out.append(f"  steps: {len(t)} of {case.n_steps()} ({span}); frames: {len(ft)}")
        if len(t):
            d = f["diagnostics"]
            out.append(f"  max speed {d['max_speed'][:].max():.4g} m/s, max Courant {d['courant'][:].max():.3g}, "
                  f"CG iterations median {int(sorted(d['cg_iterations'][:])[len(t) // 2])}, "
                  f"max residual {d['cg_residual'][:].max():.3g}")
        for n in f["probes"]:
            if n != "time" and len(t):
                v = f["probes"][n][:]
                out.append(f"  probe {n}: min {v.min():.4g}, max {v.max():.4g}, last {v[-1]:.4g}")
        out.append(f"  resumable: {'yes, from t = %.6g s' % f['restart/time'][()] if 'restart' in f else 'no'}")
        out.append(f"  config: jaxmps {f['config'].attrs.get('jaxmps_version')}, jax {f['config'].attrs.get('jax_version')}; "
              f"{f['config'].attrs.get('velocity_frame')}")
    return out
