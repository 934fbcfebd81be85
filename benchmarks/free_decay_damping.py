"""The mode-1 free-decay damping rate against Lamb's viscous estimate, per resolution:

    .venv/bin/python benchmarks/free_decay_damping.py [--l0 0.04,0.02,0.01] [--t-end 12] [--set K=V --tag T]
        [--explore-l0 0.04 --explore-t-end 8]

free-decay-2d (a 5 mm mode-1 wave released in the 1 m x 0.2 m tank, settled as the case says) at
each l0 with its own time step, on the default scheme (`--set 'solver.method.scheme="paper"' --tag
paper` for the paper's). Read: the side column's envelope decay rate (`analysis.envelope_growth_rate`
over the record after its first period) and its frequency (the least-squares sinusoid), against
`theory.viscous_damping` (Lamb: bulk 2 nu k^2 and the Stokes layers of the no-slip walls, water) and
against a tenth of kappa_v omega_1 / 4 at kappa_v = 0.14 (the default Faraday case's forcing): the
damping a solver may add and still let that case grow near Mathieu's rate. The frequency is given
against omega_1 of the case's depth (h = 0.2 m) and of the scene's own still level (`Scene.still_level`:
the fluid's volume over the floor on wall particles, its whole layers on planes; 0.181-0.205 m
here), which tells the solver's frequency error from the packing's. A second table takes
one setting at a time at `--explore-l0` (what moves the damping: the time step, the Laplacian's
radius, the viscosity, the source's mixing, the scheme). Writes
benchmarks/results/free_decay_damping.md (or results/<tag>/).
"""
from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
import variants  # noqa: E402
from jaxmps import analysis, casefile, cases, theory  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402


EXPLORE = ("time.dt/2", "solver.operators.re_laplacian=3.1", "fluid.viscosity=1e-9", "solver.method.gamma=0.0",
           'solver.method.scheme="paper"')


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--l0", default="0.04,0.02,0.01")
    ap.add_argument("--t-end", type=float, default=12.0)
    ap.add_argument("--explore-l0", type=float, default=0.04)
    ap.add_argument("--explore-t-end", type=float, default=8.0)
    variants.add_arguments(ap)
    args = ap.parse_args()
    base = cases.get("free-decay-2d")
    B, h, nu = base.scene.tank[0], base.scene.depth, base.fluid.viscosity
    w1 = theory.omega_n(1, B, h)
    lamb = theory.viscous_damping(1, B, h, nu)
    aim = 0.1 * 0.14 * w1 / 4
    rows = ["| l0 [m] | dt [s] | particles (fluid) | damping [1/s] | Lamb's estimate [1/s] | damping / Lamb | "
            "damping / aim (0.1 kappa_v omega_1 / 4) | omega / omega_1 | still level [m] | omega / omega_1 there | "
            "ms per step | wall [s] |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    def measure(l0, t_end, sets):
        at = base.at_resolution(l0)
        sets = [f"time.dt={at.time.dt / 2}" if x == "time.dt/2" else x for x in sets]  # half the l0's own step
        case = casefile.apply_sets(at, [f"time.t_end={t_end}", *sets])
        t0 = time.perf_counter()
        setup = case.build()
        marks = []
        r = Simulation(setup).run(t_end=case.time.t_end, state=setup.start,
                                  on_chunk=lambda c: marks.append(time.perf_counter()))
        wall = time.perf_counter() - t0
        if r.status != 0:
            return f"| {l0} | {case.time.dt} | - | {r.message} | | | | | | | | {wall:.0f} |"
        t, eta = r.time, r.probes["side-column"]
        damping = -analysis.envelope_growth_rate(t, eta, (2 * math.pi / w1, t[-1]))
        omega = analysis.fitted_frequency(t, eta, w1)
        level = setup.scene.still_level
        w_level = theory.omega_n(1, B, level)
        ms = 1e3 * float(np.median(np.diff(marks))) / case.time.chunk_steps
        return (f"| {l0} | {case.time.dt} | {setup.scene.position.shape[0]} ({setup.scene.n_fluid}) | "
                f"{damping:.4f} | {lamb:.4f} | {damping / lamb:.1f} | {damping / aim:.2f} | {omega / w1:.4f} | "
                f"{level:.4f} | {omega / w_level:.4f} | {ms:.1f} | {wall:.0f} |")
    for l0 in (float(x) for x in args.l0.split(",")):
        rows.append(measure(l0, args.t_end, args.sets))
        print(rows[-1], flush=True)
    explore = [f"## One setting at a time, l0 = {args.explore_l0} m, {args.explore_t_end} s", "",
               "| setting | " + rows[0][2:], "|---" + rows[1]]
    for setting in ("", *EXPLORE):
        explore.append(f"| {setting or 'default'} " + measure(args.explore_l0, args.explore_t_end,
                                                              [*args.sets, *([setting] if setting else [])]))
        print(explore[-1], flush=True)
    out = variants.results_dir(HERE / "results", args.tag) / "free_decay_damping.md"
    out.write_text("\n".join([
        "# Mode-1 free-decay damping against Lamb's viscous estimate", "",
        f"`benchmarks/free_decay_damping.py --l0 {args.l0} --t-end {args.t_end}{variants.flags(args)}` on "
        f"{platform.machine()}, Python {platform.python_version()}; free-decay-2d (5 mm mode-1 wave, B = {B} m, "
        f"h = {h} m, nu = {nu} m^2/s), omega_1 = {w1:.4f} rad/s; the aim is 0.1 kappa_v omega_1 / 4 = {aim:.4f} 1/s "
        "at kappa_v = 0.14.", "", *rows, "", *explore, ""]))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
