"""The stable-step trade: linear stability, quiet still water and wave damping, by surface closure.

    .venv/bin/python benchmarks/schemes.py [--only 0 2 ...] [--out results/schemes.md]

A closure that quiets still water by damping the waves is no fix, so each variant of the 2D
scheme (packing; surface closure `solver.method.surface_closure`, the flag of eqs. 10-11 or a ramp in
n/n0; the weight of eq. 13's virtual particles `solver.method.surface_virtual`, and the pressure its
excess over 1 holds, `solver.method.surface_virtual_excess`: the atmosphere or the row's last pressure;
the density mixing gamma, and which density deviation sources pressure,
`solver.method.density_deviation`) is measured three ways in one row:
- linear stability: the spectral radius of the settled still-water step at l0 = 0.04 and 0.02 m
  (benchmarks/linear_stability.py, float64; the largest mode, negative: period 2);
- free decay (free-decay-2d, a 5 mm mode-1 wave, l0 = 0.02 m, 6 s, float32): the period of the
  side column probe over 3 linear periods against linear theory, and its envelope decay rate
  beside the viscous estimate theory.viscous_damping (water, no-slip bottom and side walls:
  0.0031 1/s, the physical damping; the 0.7 mm wall layer is not resolved at these spacings);
- still water (benchmarks/still_water.py at l0 = 0.02 m, settled 1 s, 5 s): the late half's
  largest speed and rms speed over sqrt(g h), the bottom pressure against rho g (h + l0/2), its
  step-to-step change, CG iterations.
About 2 min per row on 2 cores, 30 min in all. `results/schemes.md` holds rows 0-8 (the
excess weight at the atmosphere), `results/last_pressure/schemes.md` rows 9-16
(`--only 9 10 11 12 13 14 15 16 --out ...`; 15-16: the compression-only density source).
"""
from __future__ import annotations

import argparse
import datetime
import math
import pathlib
import platform
import sys

import jax

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import accuracy  # noqa: E402
import linear_stability  # noqa: E402
import still_water  # noqa: E402

from jaxmps import analysis, casefile, cases, theory  # noqa: E402

HERE = pathlib.Path(__file__).parent
HEX = 'solver.method.packing="hexagonal"'
RAMP = 'solver.method.surface_closure="ramp"'
FLAG = 'solver.method.surface_closure="flag"'
# where the virtual particles beyond the first weight sit: the atmosphere (p = 0) or the row's last pressure
ATM = 'solver.method.surface_virtual_excess="atmosphere"'
LAST = 'solver.method.surface_virtual_excess="last_pressure"'
VARIANTS = [  # (label, --set assignments)
    ("paper (square, flag, weight 1)", ['solver.method.scheme="paper"']),
    ("first stable (hexagonal, flag, weight 6) at the atmosphere", [HEX, FLAG, "solver.method.surface_virtual=6", ATM]),
    ("hexagonal, flag, weight 1 at the atmosphere", [HEX, FLAG, "solver.method.surface_virtual=1", ATM]),
    ("hexagonal, flag, weight 4 at the atmosphere", [HEX, FLAG, "solver.method.surface_virtual=4", ATM]),
    ("hexagonal, ramp, weight 6 at the atmosphere", [HEX, RAMP, "solver.method.surface_virtual=6", ATM]),
    ("hexagonal, ramp, weight 4 at the atmosphere (stable before)", [HEX, RAMP, "solver.method.surface_virtual=4", ATM]),
    ("hexagonal, ramp, weight 3 at the atmosphere", [HEX, RAMP, "solver.method.surface_virtual=3", ATM]),
    ("hexagonal, ramp, weight 2 at the atmosphere", [HEX, RAMP, "solver.method.surface_virtual=2", ATM]),
    ("square, ramp, weight 4 at the atmosphere", ['solver.method.scheme="paper"', RAMP, "solver.method.surface_virtual=4"]),
    ("stable (hexagonal, ramp, weight 4 at the last pressure)", ['solver.method.scheme="stable"']),
    ("hexagonal, flag, weight 4 at the last pressure", [HEX, FLAG, "solver.method.surface_virtual=4", LAST]),
    ("hexagonal, ramp, weight 2 at the last pressure", [HEX, RAMP, "solver.method.surface_virtual=2", LAST]),
    ("stable, gamma 0.005", ['solver.method.scheme="stable"', "solver.method.gamma=0.005"]),
    ("stable, gamma 0.003", ['solver.method.scheme="stable"', "solver.method.gamma=0.003"]),
    ("square, flag, weight 4 at the last pressure", ['solver.method.scheme="paper"', "solver.method.surface_virtual=4", LAST]),
    ("stable, compression-only density source", ['solver.method.scheme="stable"', 'solver.method.density_deviation="compression"']),
    ("paper, compression-only density source", ['solver.method.scheme="paper"', 'solver.method.density_deviation="compression"']),
]
W1 = theory.omega_n(1, 1.0, 0.2)


def free_decay(sets, l0=0.02, duration=6.0):
    case = casefile.apply_sets(cases.get("free-decay-2d").at_resolution(l0), sets)
    _, r, _, _ = accuracy.timed_run(case, duration)
    first = r.time < 3 * 2 * math.pi / W1
    period = 2 * math.pi / analysis.fitted_frequency(r.time[first], r.probes["side-column"][first], W1)
    decay = -analysis.envelope_growth_rate(r.time, r.probes["side-column"], (0.0, duration))
    return period / (2 * math.pi / W1) - 1, decay


def radius(sets, l0):
    jax.config.update("jax_enable_x64", True)
    try:
        s = linear_stability.spectrum(sets, l0)
    finally:
        jax.config.update("jax_enable_x64", False)
    top = linear_stability.fmt(s["modes"][0]["value"]) if s["modes"] else "-"
    return s["radius"], top


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", type=int, nargs="*")
    ap.add_argument("--out", default=str(HERE / "results" / "schemes.md"))
    a = ap.parse_args()
    variants = [VARIANTS[i] for i in a.only] if a.only else VARIANTS
    viscous = theory.viscous_damping(1, 1.0, 0.2, cases.get("free-decay-2d").fluid.viscosity)
    lines = ["# The stable-step trade: linear stability, free decay and still water by closure (2D)", "",
             f"Made by `.venv/bin/python benchmarks/schemes.py{' --only ' + ' '.join(map(str, a.only)) if a.only else ''}` "
             f"on {datetime.date.today()}, {platform.machine()}, jax {jax.__version__}. What each column is: the "
             f"docstring of benchmarks/schemes.py. Viscous decay estimate of mode 1: {viscous:.4f} 1/s.", "",
             "| variant | radius 0.04 m (largest) | radius 0.02 m (largest) | free-decay period % | decay 1/s | "
             "still max speed % | mean flow % | bottom p % | step-to-step % | CG |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, sets in variants:
        r4, t4 = radius(sets, 0.04)
        r2, t2 = radius(sets, 0.02)
        period, decay = free_decay(sets)
        m = still_water.measure(sets, 0.02, 1.0, 5.0)
        row = (f"| {label} | {r4:.4f} ({t4}) | {r2:.4f} ({t2}) | {100 * period:+.2f} | {decay:.3f} | "
               f"{100 * m['max speed']:.2f} | {100 * m['mean flow']:.2f} | {100 * m['bottom pressure']:+.2f} | "
               f"{100 * m['step-to-step']:.2f} | {m['cg']:.1f} |")
        print(row, flush=True)
        lines.append(row)
        pathlib.Path(a.out).write_text("\n".join(lines) + "\n")  # row by row: a long run keeps what it has


if __name__ == "__main__":
    main()
