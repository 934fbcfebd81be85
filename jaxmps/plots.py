"""Plots of a run file: snapshots, probe histories, wave-probe spectra and diagnostics (PNG)."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from . import analysis, theory
from .io import read_case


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
            fl = kind == 0
            # one colour scale for every snapshot, set by the bulk of the fluid's pressures: a few
            # impact or splash particles do not hide the hydrostatic field (they show as the end colour)
            fluid_p = np.concatenate([f["frames/pressure"][k][fl] for k in picks])
            vmin = min(0.0, float(np.percentile(fluid_p, 0.5)))
            vmax = max(float(np.percentile(fluid_p, 99.5)), vmin + 1.0)
            for ax, k in zip(axes[0], picks):
                r = f["frames/position"][k]
                p = f["frames/pressure"][k]
                ax.scatter(r[~fl, 0], r[~fl, -1], s=2, c="0.6")
                sc = ax.scatter(r[fl, 0], r[fl, -1], s=3, c=p[fl], cmap="viridis", vmin=vmin, vmax=vmax)
                ax.set_aspect("equal")
                ax.set_title(f"t = {times[k]:.3f} s")
                ax.set_xlabel("x [m]")
            axes[0][0].set_ylabel("height [m]")
            fig.colorbar(sc, ax=axes[0].tolist(), label="pressure [Pa]", shrink=0.8, extend="both")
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
    case = read_case(f)
    waves = [p.name for p in case.probes if p.kind in ("wave", "wave-column") and p.name in names]
    if not waves or len(t) < 16:
        return None
    unit, label = 1.0, "omega [rad/s]"
    if case.scene.type == "tank":
        unit = theory.omega_n(1, case.scene.tank[0], case.scene.depth, case.gravity)
        label = "omega / omega_1"
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for n in waves:
        om, amp = analysis.spectrum(t, f["probes"][n][:], unit=unit)
        keep = om <= (6.0 if unit != 1.0 else om.max())
        ax.plot(om[keep], 1e3 * amp[keep], label=n)
    ax.set_xlabel(label)
    ax.set_ylabel("amplitude [mm]")
    ax.legend()
    fig.tight_layout()
    ax.set_title(f"{case.name}: wave-probe spectra (Hann window, t = {t[0]:.3g}-{t[-1]:.3g} s)")
    return fig


def plot_sweep(path, out_dir=None, grown_rate: float = 0.02) -> list[Path]:
    """A sweep file's figures: the maximum wall elevation against omega_v / omega_1 (the paper's
    Fig. 9), one line per amplitude (or kappa_v), and a stability map, kappa_v against
    omega_v / omega_1 with each member marked grown (envelope growth rate above `grown_rate`
    1/s over the second half of its record) or not, failed members as red crosses, and the
    first Mathieu tongues of modes 1-6 from linear theory drawn over it."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    out_dir = Path(out_dir or path.parent)
    written = []
    with h5py.File(path, "r") as f:
        case = read_case(f)
        w1 = float(f.attrs.get("omega_1", np.nan))
        m = {k: f["members"][k][:] for k in f["members"]}
        if "summary" not in f or "motion.heave_omega" not in m:
            return written
        s = {k: f["summary"][k][:] for k in f["summary"]}
        status = f["status"][:]
    omega = m["motion.heave_omega"] / w1
    a_v = m.get("motion.heave_amplitude", np.full(len(omega), case.motion.heave_amplitude))
    kappa = m.get("kappa_v", a_v * m["motion.heave_omega"] ** 2 / case.gravity)
    groups = kappa if "kappa_v" in m else a_v
    fig, ax = plt.subplots(figsize=(8, 4))
    for g in np.unique(groups):
        sel = groups == g
        order = np.argsort(omega[sel])
        label = f"kappa_v = {g:.3g}" if "kappa_v" in m else f"a_v = {g * 1e3:.3g} mm"
        ax.plot(omega[sel][order], 1e3 * s["max_wall_elevation"][sel][order], "o-", label=label)
        bad = sel & (status != 0)
        ax.plot(omega[bad], 1e3 * s["max_wall_elevation"][bad], "rx", ms=9)
    ax.set_xlabel("omega_v / omega_1")
    ax.set_ylabel("max elevation at the x = 0 wall [mm]")
    ax.set_title(f"{case.name}: maximum wall elevation (red x: member stopped early)")
    ax.legend()
    fig.tight_layout()
    written.append(out_dir / "sweep_wall_elevation.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4.5))
    k_max = max(1.2 * float(np.max(kappa)), 0.1)
    ks = np.linspace(0.005, k_max, 80)
    B, h = case.scene.tank[0], case.scene.depth
    x_lo, x_hi = min(omega.min(), 1.5) * 0.9, max(omega.max(), 2.5) * 1.05
    drawn = False
    for n in range(1, 7):
        wn = theory.omega_n(n, B, h, case.gravity)
        if not x_lo < 2 * wn / w1 < x_hi:
            continue
        edges = [theory.first_tongue(wn, k) for k in ks]
        lo = np.array([e[0] if e else np.nan for e in edges]) / w1
        hi = np.array([e[1] if e else np.nan for e in edges]) / w1
        ax.plot(lo, ks, "k-", lw=0.8)
        ax.plot(hi, ks, "k-", lw=0.8, label=None if drawn else "first Mathieu tongues (linear, undamped)")
        drawn = True
        ax.text(2 * wn / w1, k_max * 0.97, f"2w{n}", ha="center", va="top", fontsize=8)
    grown = (s["growth_rate"] > grown_rate) & (status == 0)
    ok = status == 0
    ax.plot(omega[grown], kappa[grown], "o", color="tab:blue", label=f"grew (> {grown_rate} 1/s)")
    ax.plot(omega[ok & ~grown], kappa[ok & ~grown], "o", mfc="none", color="tab:blue", label="did not grow")
    ax.plot(omega[~ok], kappa[~ok], "rx", ms=9, label="stopped early")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(0, k_max)
    ax.set_xlabel("omega_v / omega_1")
    ax.set_ylabel("kappa_v = a_v omega_v^2 / g")
    ax.set_title(f"{case.name}: stability map")
    ax.legend(fontsize=8)
    written.append(out_dir / "sweep_stability.png")
    fig.savefig(written[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return written


def plot_fit(path, out_dir=None) -> list[Path]:
    """fit.png from a fit file (calibrate.write): the loss against iteration, each parameter's
    path with its fitted value's 2-standard-error band, and the data beside the fitted model."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    out_dir = Path(out_dir or path.parent)
    with h5py.File(path, "r") as f:
        h = {k: f["history"][k][:] for k in f["history"]}
        names = [k for k in h if k != "loss" and not k.startswith("gradient:")]
        probes = [k for k in f["data"] if k != "time"]
        se = {k: float(f["uncertainty"][k][()]) for k in f["uncertainty"]} if "uncertainty" in f else {}
        fig, axes = plt.subplots(1, 1 + len(names) + len(probes), figsize=(4.2 * (1 + len(names) + len(probes)), 3.6),
                                 squeeze=False)
        ax = axes[0, 0]
        ax.semilogy(h["loss"], "k.-")
        ax.set_xlabel("iteration")
        ax.set_ylabel("loss (mean square misfit / data variance)")
        for ax, n in zip(axes[0, 1:], names):
            fitted = float(f.attrs.get(f"fitted:{n}", h[n][-1]))
            ax.plot(h[n], "b.-", label="path")
            if np.isfinite(se.get(n, np.nan)):
                ax.axhspan(fitted - 2 * se[n], fitted + 2 * se[n], color="tab:orange", alpha=0.35,
                           label=f"fitted {fitted:.4g} +- 2 x {se[n]:.2g}")
            ax.axhline(fitted, color="tab:orange", lw=1)
            ax.set_xlabel("iteration")
            ax.set_ylabel(n)
            ax.legend(fontsize=7)
        t = f["data/time"][:]
        tm = f["model/time"][:] if "time" in f["model"] else t
        for ax, p in zip(axes[0, 1 + len(names):], probes):
            ax.plot(t, f["data"][p][:], "k.", ms=3, label="data")
            ax.plot(tm, f["model"][p][:], "r-", label="fitted model")
            ax.set_xlabel("t [s] (the record's clock)")
            ax.set_ylabel(p)
            ax.legend(fontsize=7)
        fig.suptitle(str(f.attrs["message"])[:160], fontsize=8)
    fig.tight_layout()
    out = out_dir / "fit.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return [out]
