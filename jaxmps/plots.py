"""Plots of a run file: snapshots, probe histories and diagnostics (PNG)."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np


def plot_run(path, out_dir=None, snapshots: int = 4) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    out_dir = Path(out_dir or path.parent)
    written = []
    with h5py.File(path, "r") as f:
        kind = f["kind"][:]
        times = f["frames/time"][:]
        if len(times):
            picks = np.unique(np.linspace(0, len(times) - 1, min(snapshots, len(times))).astype(int))
            fig, axes = plt.subplots(1, len(picks), figsize=(4.5 * len(picks), 3.6), squeeze=False)
            for ax, k in zip(axes[0], picks):
                r = f["frames/position"][k]
                p = f["frames/pressure"][k]
                fl = kind == 0
                ax.scatter(r[~fl, 0], r[~fl, -1], s=2, c="0.6")
                sc = ax.scatter(r[fl, 0], r[fl, -1], s=3, c=p[fl], cmap="viridis")
                ax.set_aspect("equal")
                ax.set_title(f"t = {times[k]:.3f} s")
                ax.set_xlabel("x [m]")
            axes[0][0].set_ylabel("height [m]")
            fig.colorbar(sc, ax=axes[0].tolist(), label="pressure [Pa]", shrink=0.8)
            written.append(out_dir / "snapshots.png")
            fig.savefig(written[-1], dpi=110)
            plt.close(fig)
        d = f["diagnostics"]
        fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        t = d["time"][:]
        axes[0].plot(t, d["max_speed"][:]); axes[0].set_ylabel("max speed [m/s]")
        axes[1].plot(t, d["cg_iterations"][:]); axes[1].set_ylabel("CG iterations")
        axes[2].semilogy(t, np.maximum(d["cg_residual"][:], 1e-12)); axes[2].set_ylabel("CG residual")
        axes[2].set_xlabel("t [s]")
        written.append(out_dir / "diagnostics.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
        names = [n for n in f["probes"] if n != "time"]
        if names:
            fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.4 * len(names)), sharex=True, squeeze=False)
            tp = f["probes/time"][:]
            for ax, n in zip(axes[:, 0], names):
                ax.plot(tp, f["probes"][n][:])
                ax.set_ylabel(n)
            axes[-1, 0].set_xlabel("t [s]")
            written.append(out_dir / "probes.png")
            fig.savefig(written[-1], dpi=110)
            plt.close(fig)
    return written
