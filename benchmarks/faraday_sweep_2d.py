"""A 2D heave-frequency sweep from below 2 omega_1 to above 2 omega_5: which standing mode does
the tank pick at each forcing frequency? (The paper found the n-th mode near 2 omega_n.)

    .venv/bin/python benchmarks/faraday_sweep_2d.py [--l0 0.02] [--count 16] [--kappa 0.5]
                                                    [--t-end 15] [--group 1] [--redraw] [--set K=V --tag T]

The paper's tank (B = 1 m, h = 0.2 m) as a 2D slice, heave at kappa_v fixed, after the paper's
sway perturbation (0.2 mm at omega_1 for 2 s) and a 2 s settling. Eleven smooth (column-height)
wave probes across the tank give the surface eta(x, t); its projection on cos(n pi x / B),
n = 1..6, gives modal amplitudes, and the mode with the largest rms over the last third of the
run (its standard deviation: the time mean is a static shape, not a wave) is the one the tank
picked. Members run through `jaxmps.sweep` in groups of `--group` (batches of that size; 1 runs
them one after another, the faster on a CPU). Each l0's rows are kept in
benchmarks/results/faraday_sweep_2d/l0_<l0>.json; the table (benchmarks/results/faraday_sweep_2d.md)
and the figure (.png: modal amplitudes, and the picked mode beside the first Mathieu tongue of
each mode from linear theory, undamped, at this kappa_v) are drawn from every l0 kept, one column
each. `--redraw` only redraws them from the kept rows. `--set` runs the members under other
settings (a scheme), `--tag` keeps that variant's rows, table and figure in results/<tag>/.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

import variants
from jaxmps import casefile, cases, sweep, theory
from jaxmps.cases import ProbeSpec

B, H = 1.0, 0.2
N_MODES = 6
XS = np.linspace(0.05, 0.95, 11)
# a member whose largest modal rms stays below this grew no mode: the particle-scale jitter reads
# 0.1-0.7 mm at l0 = 0.01-0.02 m (the quiet members of both runs), a resonant mode 5-60 mm
GREW_M = 2e-3


def modal_amplitudes(t, eta):
    """Least-squares amplitudes a_n(t) of eta(x, t) = sum_n a_n cos(n pi x / B) + mean."""
    basis = np.stack([np.ones_like(XS)] + [np.cos(n * np.pi * XS / B) for n in range(1, N_MODES + 1)], 1)
    coef, *_ = np.linalg.lstsq(basis, eta, rcond=None)  # eta: (11, T)
    return coef[1:]  # (N_MODES, T)


RESULTS = Path(__file__).parent / "results"


def run(args) -> dict:
    """Run the sweep at args.l0; its rows as plain data."""
    w = [theory.omega_n(n, B, H) for n in range(1, N_MODES + 1)]
    omegas = np.linspace(1.6 * w[0], 2.2 * w[4], args.count)
    base = casefile.apply_sets(cases.get("faraday-validation-probe-2d").at_resolution(args.l0), args.sets)
    probes = tuple(ProbeSpec(f"x{x:.2f}", "wave-column", (float(x),)) for x in XS) + (ProbeSpec("wall-max", "wall-max"),)
    case = dataclasses.replace(base, name="faraday-sweep-2d", probes=probes,
                               time=dataclasses.replace(base.time, t_end=args.t_end))
    rows = []
    t0 = time.perf_counter()
    for start in range(0, len(omegas), args.group):
        ws = omegas[start:start + args.group]
        amps = [theory.amplitude_from_kappa(args.kappa, om) for om in ws]
        r = sweep.run(case, {"motion.heave_omega": list(ws), "motion.heave_amplitude": amps}, batch_size=args.group)
        for m, om in enumerate(ws):
            t = r.batch.time[m]
            eta = np.stack([r.batch.probes[p.name][m] for p in probes[:-1]])
            a = modal_amplitudes(t, eta)
            late = t > t[-1] * 2 / 3 if len(t) else slice(0)
            # the time mean is a static surface shape (the column probes near the walls read a
            # few mm of meniscus-like offset that projects on the even modes): not a wave
            rms = np.std(a[:, late], axis=1) if len(t) else np.full(N_MODES, np.nan)
            n = int(np.nanargmax(rms)) + 1 if np.all(np.isfinite(rms)) else 0
            rows.append(dict(omega=float(om), a_v=float(amps[m]), mode=n, rms=[float(v) for v in rms],
                             wall_max=float(r.summary["max_wall_elevation"][m]), status=r.message[m]))
        print(f"{min(start + args.group, len(omegas))}/{len(omegas)} members, {time.perf_counter() - t0:.0f} s",
              flush=True)
    command = (f".venv/bin/python benchmarks/faraday_sweep_2d.py --l0 {args.l0} --count {args.count} "
               f"--kappa {args.kappa} --t-end {args.t_end} --group {args.group}{variants.flags(args)}")
    return dict(l0=args.l0, kappa=args.kappa, t_end=args.t_end, command=command,
                seconds=time.perf_counter() - t0, rows=rows)


def draw(kept: list, results: Path):
    """The table and the figure from every kept l0 (finest last), into `results`."""
    w = [theory.omega_n(n, B, H) for n in range(1, N_MODES + 1)]
    lines = ["# 2D heave-frequency sweep: which mode does the tank pick?", "",
             f"Tank B = {B} m, h = {H} m; modal rms amplitudes (standard deviation about the time mean) over the "
             "last third of each run, from 11 column-height probes. `tongue` is the first Mathieu tongue of the "
             "picked mode from linear theory (undamped, at this kappa_v), in omega_v / omega_1; `-`: no mode's rms reached "
             f"{1e3 * GREW_M:.0f} mm (the particle-scale jitter reads 0.1-0.7 mm).",
             "Linear theory: " + ", ".join(f"2 omega_{n}/omega_1 = {2 * w[n - 1] / w[0]:.2f}" for n in range(1, 6)), ""]
    for k in kept:
        lines += [f"## l0 = {k['l0']} m, kappa_v = {k['kappa']}, {k['t_end']} s after settling", "",
                  f"Command: `{k['command']}` ({k['seconds']:.0f} s on this machine)", "",
                  "| omega_v / omega_1 | a_v [mm] | picked mode n | 2 omega_n / omega_1 | tongue | rms a_1..a_6 [mm] | "
                  "max wall elevation [mm] | status |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in k["rows"]:
            n = r["mode"] if max(r["rms"]) >= GREW_M else 0  # 0: no mode grew, the largest rms is the jitter's
            tongue = theory.first_tongue(w[n - 1], k["kappa"]) if n else None
            lines.append(f"| {r['omega'] / w[0]:.2f} | {1e3 * r['a_v']:.2f} | {n or '-'} | "
                         f"{f'{2 * w[n - 1] / w[0]:.2f}' if n else '-'} | "
                         f"{f'{tongue[0] / w[0]:.2f}-{tongue[1] / w[0]:.2f}' if tongue else '-'} | "
                         f"{' '.join(f'{1e3 * v:.2f}' for v in r['rms'])} | {1e3 * r['wall_max']:.1f} | {r['status']} |")
        lines.append("")
    (results / "faraday_sweep_2d.md").write_text("\n".join(lines))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cols = len(kept)
    fig, axes = plt.subplots(2, cols, figsize=(7 * cols, 6.5), sharex=True, squeeze=False)
    for c, k in enumerate(kept):
        top, bottom = axes[0, c], axes[1, c]
        x = np.array([r["omega"] for r in k["rows"]]) / w[0]
        rms = np.array([r["rms"] for r in k["rows"]])
        for n in range(N_MODES):
            top.plot(x, 1e3 * rms[:, n], "o-", ms=3, label=f"mode {n + 1}")
        top.set_yscale("log")
        top.set_ylabel("modal rms amplitude [mm]")
        top.legend(fontsize=7, ncol=3)
        top.set_title(f"2D heave sweep, kappa_v = {k['kappa']}, l0 = {k['l0']} m")
        for n in range(1, N_MODES + 1):
            tongue = theory.first_tongue(w[n - 1], k["kappa"])
            if tongue:
                bottom.fill_betweenx([n - 0.3, n + 0.3], tongue[0] / w[0], tongue[1] / w[0], color="C0", alpha=0.2,
                                     lw=0, label="first Mathieu tongue (linear, undamped)" if n == 1 else None)
            bottom.plot([2 * w[n - 1] / w[0]] * 2, [n - 0.3, n + 0.3], color="C0", lw=1)
        grew = np.array([max(r["rms"]) >= GREW_M for r in k["rows"]])
        picked = np.array([r["mode"] for r in k["rows"]])
        bottom.plot(x[grew], picked[grew], "ks", label="picked mode (largest late rms)")
        bottom.plot(x[~grew], picked[~grew], "s", mfc="none", mec="0.5",
                    label=f"largest rms under {1e3 * GREW_M:.0f} mm: no mode grew")
        bottom.set_ylabel("mode n")
        bottom.set_xlabel("omega_v / omega_1 (bars: 2 omega_n / omega_1)")
        bottom.set_yticks(range(1, N_MODES + 1))
        bottom.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(results / "faraday_sweep_2d.png", dpi=100)
    print(f"wrote {results / 'faraday_sweep_2d.md'} and .png")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--count", type=int, default=16)
    ap.add_argument("--kappa", type=float, default=0.5)
    ap.add_argument("--t-end", type=float, default=15.0)
    ap.add_argument("--group", type=int, default=1)
    ap.add_argument("--redraw", action="store_true", help="only redraw the table and figure from the kept rows")
    variants.add_arguments(ap)
    args = ap.parse_args()
    results = variants.results_dir(RESULTS, args.tag)
    kept_dir = results / "faraday_sweep_2d"
    kept_dir.mkdir(parents=True, exist_ok=True)
    if not args.redraw:
        (kept_dir / f"l0_{args.l0}.json").write_text(json.dumps(run(args), indent=1))
    kept = sorted((json.loads(p.read_text()) for p in kept_dir.glob("l0_*.json")), key=lambda k: -k["l0"])
    draw(kept, results)


if __name__ == "__main__":
    main()
