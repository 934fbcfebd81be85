"""Plots of a run file: snapshots, probe histories, wave-probe spectra and diagnostics (PNG)."""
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
            spec = _spectrum_plot(f, names, tp, plt)
            if spec is not None:
                written.append(out_dir / "spectrum.png")
                spec.savefig(written[-1], dpi=110)
                plt.close(spec)
    return written


def _spectrum_plot(f, names, t, plt):
    """Amplitude spectra of the wave probes (the paper's Fig. 6 style): in units of omega_1 of
    the tank along x for a tank case, in rad/s otherwise. None without wave probes or samples."""
    from . import analysis
    from .io import read_case
    case = read_case(f)
    waves = [p.name for p in case.probes if p.kind in ("wave", "wave-column") and p.name in names]
    if not waves or len(t) < 16:
        return None
    unit, label = 1.0, "omega [rad/s]"
    if case.scene.type == "tank":
        from .theory import omega_n
        unit = omega_n(1, case.scene.tank[0], case.scene.depth, case.gravity)
        label = "omega / omega_1"
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for n in waves:
        om, amp = analysis.spectrum(t, f["probes"][n][:], unit=unit)
        keep = om <= (6.0 if unit != 1.0 else om.max())
        ax.plot(om[keep], 1e3 * amp[keep], label=n)
    ax.set_xlabel(label)
    ax.set_ylabel("amplitude [mm]")
    ax.legend()
    ax.set_title(f"{case.name}: wave-probe spectra (Hann window, t = {t[0]:.3g}-{t[-1]:.3g} s)")
    return fig
