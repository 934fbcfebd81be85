"""A 2D heave-frequency sweep from below 2 omega_1 to above 2 omega_5: which standing mode does
the tank pick at each forcing frequency? (The paper found the n-th mode near 2 omega_n.)

    .venv/bin/python benchmarks/faraday_sweep_2d.py [--l0 0.02] [--count 16] [--kappa 0.5]
                                                    [--t-end 15] [--group 4]

The paper's tank (B = 1 m, h = 0.2 m) as a 2D slice, heave at kappa_v fixed, after the paper's
sway perturbation (0.2 mm at omega_1 for 2 s) and a 2 s settling. Eleven smooth (column-height)
wave probes across the tank give the surface eta(x, t); its projection on cos(n pi x / B),
n = 1..6, gives modal amplitudes, and the mode with the largest rms over the last third of the
run (its standard deviation: the time mean is a static shape, not a wave) is the one the tank
picked. Members run through `jaxmps.sweep` in vmapped groups of
`--group`. Writes benchmarks/results/faraday_sweep_2d.md (table) and .png (figure).
"""
from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from jaxmps import cases, sweep, theory
from jaxmps.cases import ProbeSpec

B, H = 1.0, 0.2
N_MODES = 6
XS = np.linspace(0.05, 0.95, 11)


def modal_amplitudes(t, eta):
    """Least-squares amplitudes a_n(t) of eta(x, t) = sum_n a_n cos(n pi x / B) + mean."""
    basis = np.stack([np.ones_like(XS)] + [np.cos(n * np.pi * XS / B) for n in range(1, N_MODES + 1)], 1)
    coef, *_ = np.linalg.lstsq(basis, eta, rcond=None)  # eta: (11, T)
    return coef[1:]  # (N_MODES, T)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--count", type=int, default=16)
    ap.add_argument("--kappa", type=float, default=0.5)
    ap.add_argument("--t-end", type=float, default=15.0)
    ap.add_argument("--group", type=int, default=4)
    args = ap.parse_args()
    w = [theory.omega_n(n, B, H) for n in range(1, N_MODES + 1)]
    omegas = np.linspace(1.6 * w[0], 2.2 * w[4], args.count)
    base = cases.get("faraday-validation-probe-2d").at_resolution(args.l0)
    probes = tuple(ProbeSpec(f"x{x:.2f}", "wave-column", (float(x),)) for x in XS) + (ProbeSpec("wall-max", "wall-max"),)
    case = dataclasses.replace(base, name="faraday-sweep-2d", probes=probes,
                               time=dataclasses.replace(base.time, t_end=args.t_end))
    rows = []
    t0 = time.perf_counter()
    for start in range(0, len(omegas), args.group):
        ws = omegas[start:start + args.group]
        amps = [theory.amplitude_from_kappa(args.kappa, om) for om in ws]
        r = sweep.run(case, {"motion.heave_omega": list(ws), "motion.heave_amplitude": amps})
        for m, om in enumerate(ws):
            t = r.batch.time[m]
            eta = np.stack([r.batch.probes[p.name][m] for p in probes[:-1]])
            a = modal_amplitudes(t, eta)
            late = t > t[-1] * 2 / 3 if len(t) else slice(0)
            # the time mean is a static surface shape (the column probes near the walls read a
            # few mm of meniscus-like offset that projects on the even modes): not a wave
            rms = np.std(a[:, late], axis=1) if len(t) else np.full(N_MODES, np.nan)
            n = int(np.nanargmax(rms)) + 1 if np.all(np.isfinite(rms)) else 0
            rows.append((om, amps[m], n, rms, r.summary["max_wall_elevation"][m], r.message[m]))
        print(f"{min(start + args.group, len(omegas))}/{len(omegas)} members, {time.perf_counter() - t0:.0f} s",
              flush=True)
    wall = time.perf_counter() - t0
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    lines = ["# 2D heave-frequency sweep: which mode does the tank pick?", "",
             f"Command: `.venv/bin/python benchmarks/faraday_sweep_2d.py --l0 {args.l0} --count {args.count} "
             f"--kappa {args.kappa} --t-end {args.t_end} --group {args.group}` ({wall:.0f} s on this machine)", "",
             f"Tank B = {B} m, h = {H} m, l0 = {args.l0} m, kappa_v = {args.kappa}, {args.t_end} s after settling; "
             "modal rms amplitudes (standard deviation about the time mean) over the last third of each run, "
             "from 11 column-height probes.",
             "Linear theory: " + ", ".join(f"2 omega_{n}/omega_1 = {2 * w[n - 1] / w[0]:.2f}" for n in range(1, 6)), "",
             "| omega_v / omega_1 | a_v [mm] | picked mode n | 2 omega_n / omega_1 | rms a_1..a_6 [mm] | "
             "max wall elevation [mm] | status |",
             "|---|---|---|---|---|---|---|"]
    for om, a_v, n, rms, wall_max, msg in rows:
        ref = f"{2 * w[n - 1] / w[0]:.2f}" if n else "-"
        lines.append(f"| {om / w[0]:.2f} | {1e3 * a_v:.2f} | {n or '-'} | {ref} | "
                     f"{' '.join(f'{1e3 * v:.2f}' for v in rms)} | {1e3 * wall_max:.1f} | {msg} |")
    (out / "faraday_sweep_2d.md").write_text("\n".join(lines) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    x = np.array([r[0] for r in rows]) / w[0]
    rms = np.array([r[3] for r in rows])
    for n in range(N_MODES):
        axes[0].plot(x, 1e3 * rms[:, n], "o-", label=f"mode {n + 1}")
    axes[0].set_ylabel("modal rms amplitude [mm]")
    axes[0].legend(fontsize=8, ncol=3)
    axes[1].plot(x, [r[2] for r in rows], "ks", label="picked mode")
    for n in range(1, 6):
        for ax in axes:
            ax.axvline(2 * w[n - 1] / w[0], color="0.7", lw=0.8, ls="--")
    axes[1].set_ylabel("picked mode n")
    axes[1].set_xlabel("omega_v / omega_1 (dashed: 2 omega_n / omega_1, linear theory)")
    axes[0].set_title(f"2D heave sweep, kappa_v = {args.kappa}, l0 = {args.l0} m")
    fig.tight_layout()
    fig.savefig(out / "faraday_sweep_2d.png", dpi=110)
    print(f"wrote {out / 'faraday_sweep_2d.md'} and .png")


if __name__ == "__main__":
    main()
