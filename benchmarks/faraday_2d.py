"""The paper's validation-probe case in 2D and parametric resonance at two resolutions.

    .venv/bin/python benchmarks/faraday_2d.py [--t-end 30] [--probe-l0 0.02 0.01] [--parametric-l0 0.02 0.01]
                                              [--set KEY=VALUE ... --tag NAME]

1. faraday-validation-probe-2d (omega_v = 2 omega_1, a_v = 0.02 m, kappa_v = 0.14, sway 0.0002 m
   for 2 s) at each --probe-l0: probe-1 (tank centre) and the side probe over --t-end seconds,
   history and spectrum (peaks in units of omega_1), and the growth from 5 s on read two ways (the
   envelope's slope, and analysis.floquet_fit with its drive, damping and detuning: below) against
   linear theory kappa_v omega_1 / 4 less the free-decay damping at that l0 ->
   results/faraday_validation_probe_2d.png (the finest l0) and a summary in results/faraday_2d.md.
2. parametric-2d (mode-1 start of 3 mm, omega_v = 2 omega_1, kappa_v = 0.4) at l0 = 0.02 and
   0.01 m: growth rate of the side probe against linear theory kappa_v omega_1 / 4 minus the
   damping measured in free decay at the same resolution, read two ways: the envelope's
   least-squares slope over 10 s, and analysis.floquet_fit (the growing exponent of the averaged
   equation fitted to the demodulated probe: the start from rest is half the decaying solution,
   which lowers the envelope's slope).
`--set` applies case-file assignments to every case (e.g. solver.method.scheme="stable"); `--tag NAME` (files in results/NAME/)
writes results/faraday_2d_NAME.md and faraday_validation_probe_2d_NAME.png instead.
"""
from __future__ import annotations

import argparse
from pathlib import Path


from jaxmps import analysis as an
from jaxmps import casefile, cases
from jaxmps import theory as th

OUT = Path(__file__).parent / "results"
W1 = th.omega_n(1, 1.0, 0.2)


SETS: list = []  # --set assignments, applied to every case


def run(case, t_end, l0=None):
    if l0 is not None:
        case = case.at_resolution(l0)
    case = casefile.apply_sets(case, SETS)
    r = case.run(t_end)
    print(f"{case.name} l0={case.scene.l0}: {r.message} ({r.wall_seconds:.0f} s)", flush=True)
    return r


def verdict(name, growth, peak):
    """What the probe's envelope did from 5 s on, in words (growth above 0.05 1/s counts)."""
    if growth > 0.05:
        return f"{name}: grew at {growth:+.3f} 1/s, spectral peak at {peak:.3f} omega_1"
    return f"{name}: did not grow ({growth:+.3f} 1/s), spectral peak at {peak:.3f} omega_1"


def damping(l0):
    decay = run(cases.get("free-decay-2d"), 6.0, l0)
    return -an.envelope_growth_rate(decay.time, decay.probes["side-column"], (0.0, 6.0))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--probe-l0", type=float, nargs="+", default=[0.02])
    ap.add_argument("--parametric-l0", type=float, nargs="*", default=[0.02, 0.01])
    ap.add_argument("--set", action="append", default=[], dest="sets")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    SETS[:] = args.sets
    out = OUT / args.tag.strip("_") if args.tag else OUT  # a variant's files: results/<tag>/
    out.mkdir(parents=True, exist_ok=True)
    cmd = " ".join(["benchmarks/faraday_2d.py", "--t-end", str(args.t_end), "--probe-l0", *map(str, args.probe_l0),
                    "--parametric-l0", *map(str, args.parametric_l0), *(f"--set '{s}'" for s in args.sets),
                    *(["--tag", args.tag] if args.tag else [])])
    lines = ["# Faraday waves in 2D", "", f"Made by `.venv/bin/python {cmd}`.", ""]
    decays = {}
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    case = cases.get("faraday-validation-probe-2d")
    kappa = case.motion.heave_amplitude * case.motion.heave_omega**2 / th.G
    for l0 in args.probe_l0:
        r = run(case, args.t_end, l0)
        decays[l0] = damping(l0)
        fig, ax = plt.subplots(2, 2, figsize=(12, 6))
        expect = th.growth_rate(case.motion.heave_omega, W1, kappa, decays[l0])
        lines += [f"## faraday-validation-probe-2d, l0 = {l0} m", "",
                  f"{r.message}. Linear theory: growth kappa_v omega_1 / 4 less the damping {decays[l0]:.3f} 1/s "
                  f"(free decay at this l0) = {expect:+.3f} 1/s (kappa_v = {kappa:.3f}).", "",
                  "| probe | rms first 5 s [mm] | rms last 5 s [mm] | envelope growth from 5 s [1/s] | Floquet growth "
                  "from 5 s [1/s] | its drive / damping / detuning [1/s] | spectral peak / omega_1 |",
                  "|---|---|---|---|---|---|---|"]
        said = []
        for k, name in enumerate(("probe-1", "side-column")):
            x = r.probes[name]
            ax[0, k].plot(r.time * W1, x * 1e3)
            ax[0, k].set_xlabel("t omega_1"); ax[0, k].set_ylabel(f"{name} eta [mm]")
            om, amp = an.spectrum(r.time, x, unit=W1)
            ax[1, k].plot(om, amp * 1e3); ax[1, k].set_xlim(0, 5); ax[1, k].set_xlabel("omega / omega_1")
            peak = an.dominant_frequency(r.time, x, unit=W1, min_omega=0.5)
            growth = an.envelope_growth_rate(r.time, x, (5.0, r.time[-1]))
            fit = an.floquet_fit(r.time, x, case.motion.heave_omega, (5.0, r.time[-1]))
            early, late = x[r.time < 5], x[r.time > r.time[-1] - 5]
            lines.append(f"| {name} | {1e3 * early.std():.2f} | {1e3 * late.std():.2f} | {growth:+.3f} | "
                         f"{fit.growth:+.3f} | {fit.drive:.3f} / {fit.damping:+.3f} / {fit.detuning:+.3f} | {peak:.3f} |")
            said.append(verdict(name, growth, peak))
        lines += ["", "What grew: " + "; ".join(said) + ". (probe-1 is at the tank centre, a node of mode 1.)", ""]
        if l0 == min(args.probe_l0):  # the figure shows the finest resolution run
            fig.suptitle(f"faraday-validation-probe-2d, l0 = {l0} m")
            fig.tight_layout()
            fig.savefig(out / "faraday_validation_probe_2d.png", dpi=100)
        plt.close(fig)

    if args.parametric_l0:
        lines += ["## parametric-2d: growth against linear theory", "",
                  "| l0 [m] | free-decay rate [1/s] | envelope growth [1/s] | Floquet-fit growth [1/s] | theory kappa omega_1/4 - damping [1/s] | peak / omega_1 |",
                  "|---|---|---|---|---|---|"]
    for l0 in args.parametric_l0:
        if l0 not in decays:
            decays[l0] = damping(l0)
        d = decays[l0]
        par = run(cases.get("parametric-2d"), 10.0, l0)
        g = an.envelope_growth_rate(par.time, par.probes["side-column"], (0.0, 10.0))
        fit = an.floquet_fit(par.time, par.probes["side-column"], 2 * W1, (0.0, 10.0))
        peak = an.dominant_frequency(par.time, par.probes["side-column"], unit=W1, min_omega=0.5)
        lines.append(f"| {l0} | {d:.3f} | {g:.3f} | {fit.growth:.3f} | {th.growth_rate(2 * W1, W1, 0.4, d):.3f} | {peak:.3f} |")
    (out / "faraday_2d.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
