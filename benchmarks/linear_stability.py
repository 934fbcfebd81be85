"""Linear stability of the still-water step: the spectrum of the step's Jacobian.

    .venv/bin/python benchmarks/linear_stability.py [--quick] [--out results/linear_stability.md]
    .venv/bin/python benchmarks/linear_stability.py --fine --only --out results/fine/linear_stability.md

The 2D still-water tank (1 m wide, 0.2 m deep; the last rows: still-water-3d, 0.2 m x 0.2 m x
0.1 m at its coarsest l0, 0.02 m) is settled (2 s of damped steps) and one step
is taken. The step map (r, u) -> (r', u') of the fluid particles, with the neighbour list and
the surface flags held, is then differentiated in float64 (cg_tol 1e-12: forward-mode
derivatives through the pressure solve, `jax.jvp` column by column) and its eigenvalues
computed. An eigenvalue outside the unit circle is a perturbation the discrete dynamics
amplify every step: a real negative one alternates sign each step (period 2), a real one just
above 1 grows slowly. Still water at rest is then not a stable state of the scheme, whatever
the start: the still-water jitter (tests/test_still_water.py) regrows after any damping.

For each mode of modulus above 1 the table says where it lives: the share of its weight on
surface-flagged particles and within 2 l0 of a side wall, and the ratio of its position part to
its velocity part times dt (about 1: a velocity-pressure loop; much above 1: a slow drift of
positions). The flags are held (booleans: no derivative); the ramp closure's share of surface
is a smooth function of the positions and is differentiated. A step that reads the last
pressure (`Solver.reads_last_pressure`: the stable scheme's virtual particles beyond the first
weight) has the pressure rows in its state: they join the linearised state (r, u, p), taken
after 20 steps from the settled positions so that the pressure has settled too. Rows: the
stable scheme (`solver.method.scheme = "stable"`: hexagonal packing, the ramp closure, eq. 13's virtual
particles weighted 4, the excess at the last pressure) and the paper's at 0.04 and 0.02 m (the
test's resolution), then variants of the paper's scheme at 0.04 m (benchmarks/schemes.py has the stable scheme's variants beside its
waves and still water), and the 3D tank: the stable scheme (cubic lattice), the same on the fcc
lattice, and the paper's; then each on walls as planes beside wall particles, and the close
packings (hexagonal, fcc) on planes. `--quick` runs the stable scheme at l0 = 0.04 m only (about 30 s); the
full table about 12 min (the 3D rows 2-3.5 min each).
dt is the case's 2 ms at both spacings. `--fine` adds the stable scheme at l0 = 0.01 m (dt 1 ms, a
state of about 9,900 numbers: 25 min and 4 GB); `--fine --only` runs that row alone.
"""
from __future__ import annotations

import argparse
import datetime
import pathlib
import platform

import jax
import numpy as np

from jaxmps import casefile, cases, linearise

HERE = pathlib.Path(__file__).parent
STABLE = "stable scheme (hexagonal packing, ramp closure, surface_virtual 4 at the last pressure)"
VARIANTS = [  # (label, --set assignments, l0[, case: still-water-2d unless given])
    (STABLE, ['solver.method.scheme="stable"'], 0.04),
    (STABLE, ['solver.method.scheme="stable"'], 0.02),
    ("paper scheme (square lattice, eq. 13)", ['solver.method.scheme="paper"'], 0.04),
    ("paper scheme (square lattice, eq. 13)", ['solver.method.scheme="paper"'], 0.02),
    ("uncorrected (symmetric, eqs. 5-6), paper", ['solver.method.scheme="paper"', "solver.operators.gradient=symmetric"], 0.04),
    ("classic gradient (p_j - p_min), paper", ['solver.method.scheme="paper"', "solver.operators.gradient=classic"], 0.04),
    ("gamma 0.003, paper", ['solver.method.scheme="paper"', "solver.method.gamma=0.003"], 0.04),
    ("gamma 0.03, paper", ['solver.method.scheme="paper"', "solver.method.gamma=0.03"], 0.04),
    ("no clamp of negative pressure, paper", ['solver.method.scheme="paper"', "solver.method.clamp_negative_pressure=false"], 0.04),
    ("3D: stable scheme (cubic lattice, ramp closure, surface_virtual 4 at the last pressure), wall particles",
     ['solver.method.scheme="stable"', 'scene.walls="particles"'], 0.02, "still-water-3d"),
    ("3D: stable scheme on the fcc lattice, wall particles", ['solver.method.scheme="stable"', 'solver.method.packing="fcc"',
                                                              'scene.walls="particles"'], 0.02, "still-water-3d"),
    ("3D: paper scheme (cubic lattice, eq. 13), wall particles", ['solver.method.scheme="paper"', 'scene.walls="particles"'],
     0.02, "still-water-3d"),
    # walls as planes (scene.walls) beside wall particles on the same lattice
    ("stable scheme on the square lattice, wall particles", ['solver.method.scheme="stable"', 'solver.method.packing="square"'], 0.04),
    ("stable scheme on the square lattice, walls as planes", ['solver.method.scheme="stable"', 'solver.method.packing="square"',
                                                              'scene.walls="planes"'], 0.04),
    ("paper scheme, walls as planes", ['solver.method.scheme="paper"', 'scene.walls="planes"'], 0.04),
    ("3D: stable scheme (cubic lattice), walls as planes", ['solver.method.scheme="stable"', 'scene.walls="planes"'], 0.02,
     "still-water-3d"),
    ("3D: paper scheme (cubic lattice), walls as planes", ['solver.method.scheme="paper"', 'scene.walls="planes"'], 0.02,
     "still-water-3d"),
    # the close packings on planes
    ("stable scheme (hexagonal), walls as planes", ['solver.method.scheme="stable"', 'scene.walls="planes"'], 0.04),
    ("stable scheme (hexagonal), walls as planes", ['solver.method.scheme="stable"', 'scene.walls="planes"'], 0.02),
    ("3D: stable scheme on the fcc lattice, walls as planes", ['solver.method.scheme="stable"', 'solver.method.packing="fcc"',
                                                              'scene.walls="planes"'], 0.02, "still-water-3d"),
]
# the 2D stable scheme at l0 = 0.01 m (dt 1 ms: the Courant bound; about 25 min, 4 GB): not in the
# full table's run; `--fine` adds it, `--fine --only` runs it alone
FINE = (STABLE + ", dt 1 ms", ['solver.method.scheme="stable"', "time.dt=0.001"], 0.01)


def spectrum(assignments, l0, case="still-water-2d", settle_s=2.0, columns=200):
    """`linearise.spectrum` of a variant (its assignments at l0), linearised about the paper
    scheme's settled state where the variant cannot settle."""
    return linearise.spectrum(build(assignments, l0, case), settle_s, columns,
                              fallback=build(['solver.method.scheme="paper"'], l0, case))


def build(assignments, l0, case="still-water-2d"):
    # l0 among the assignments, checked once with them (a finer l0 needs its dt in the same change)
    return casefile.apply_sets(cases.get(case), [f"scene.l0={l0}", "solver.compile.precision=\"float64\"",
                                                 "solver.pressure.cg_tol=1e-12", *assignments])


def fmt(z):
    return f"{z.real:+.4f}" if abs(z.imag) < 1e-9 else f"{z.real:+.4f}{z.imag:+.4f}i"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="the stable scheme at l0 = 0.04 m only")
    ap.add_argument("--only", type=int, nargs="*", help="run these rows of VARIANTS (0-based) only")
    ap.add_argument("--fine", action="store_true", help="add the stable scheme at l0 = 0.01 m (about 25 min)")
    ap.add_argument("--out", default=str(HERE / "results" / "linear_stability.md"))
    args = ap.parse_args()
    variants = VARIANTS[:1] if args.quick else VARIANTS
    if args.only is not None:
        variants = [VARIANTS[i] for i in args.only]
    if args.fine:
        variants = [*variants, FINE]
    jax.config.update("jax_enable_x64", True)
    rows, details = [], []
    for label, sets, l0, *case in variants:
        s = spectrum(sets, l0, *case)
        growing = s["modes"]
        period2 = [m for m in growing if abs(m["value"].imag) < 1e-9 and m["value"].real < 0]
        slow = [m for m in growing if m["value"].real > 0]
        e_fold = (1.0 / np.log(max(abs(slow[0]["value"]), 1 + 1e-12)) * s["dt"]) if slow else float("inf")
        cells = [label + s["note"], str(l0), f"{s['fluid']} ({s['surface_count']} surface)", f"{s['radius']:.4f}", str(len(period2))]
        cells += ([fmt(period2[0]["value"]), f"{period2[0]['surface']:.2f} / {period2[0]['ratio']:.2f}"] if period2
                  else ["-", "-"])
        cells.append(str(len(slow)))
        cells += ([fmt(slow[0]["value"]), f"{e_fold:.2f}",
                   f"{slow[0]['wall']:.2f} / {slow[0]['surface']:.2f} / {slow[0]['ratio']:.0f}"] if slow
                  else ["-", "-", "-"])
        cells.append(f"{s['seconds']:.0f}")
        rows.append("| " + " | ".join(cells) + " |")
        details.append(f"- {label}, l0 = {l0} m: " + ", ".join(
            f"{fmt(m['value'])} (surface {m['surface']:.2f}, walls {m['wall']:.2f}, |dr|/|du dt| {m['ratio']:.3g})"
            for m in growing[:6]))
        print(rows[-1], flush=True)
    text = "\n".join([
        "# Linear stability of the still-water step (2D tank; the 3D rows: still-water-3d; float64)",
        "",
        f"Made by `.venv/bin/python benchmarks/linear_stability.py{' --quick' if args.quick else ''}` on "
        f"{datetime.date.today()}, {platform.machine()}, jax {jax.__version__}.",
        "The settled still-water tank (1 m x 0.2 m; 3D: 0.2 m x 0.2 m x 0.1 m; dt 2 ms); eigenvalues of the Jacobian of one step",
        "(r, u) -> (r', u') of the fluid particles, neighbour list and surface flags held, pressure solved",
        "to 1e-12. A modulus above 1 is a perturbation the scheme amplifies every step; `period-2` are",
        "the real negative ones (the sign alternates each step), `slow` the real positive ones (e-fold",
        "time in seconds). `where`: weight on surface-flagged particles, and position part over velocity",
        "part times dt (near 1: a velocity-pressure loop); for slow modes also the weight within 2 l0 of",
        "a side wall first (in the 3D tank, 10 l0 wide, 64% of the cubic lattice's fluid is that near a wall).",
        "`s`: seconds to build the Jacobian.",
        "",
        "| variant | l0 m | fluid | spectral radius | period-2 modes | largest | where (surface / ratio) | "
        "slow modes | largest | e-fold s | where (walls / surface / ratio) | s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Modes of modulus above 1, largest first (at most six per variant):",
        "",
        *details,
        "",
    ])
    pathlib.Path(args.out).write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
