"""Dam break, 2D: surge-front position against time.

    .venv/bin/python benchmarks/dam_break.py [--l0 0.01] [--t-end 0.4]

The column (a = 0.25 m wide, 2a high) collapses at the left wall of a closed 1.0 m x 0.6 m box.
The front (the largest x of a fluid particle) is written non-dimensionally, Z = x / a against
T = t sqrt(2 g / a), the variables of Martin & Moyce (1952), to
benchmarks/results/dam_break_front.csv and .png, until the front reaches the right wall. Beside
it: Ritter's (1892) shallow-water dry-bed front speed 2 sqrt(g H), an analytic upper bound that
the real front (slowed by the bed and by the non-hydrostatic start) stays below.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from jaxmps import cases, probes as pb
from jaxmps.simulation import Simulation


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--l0", type=float, default=0.01)
    ap.add_argument("--t-end", type=float, default=0.4)
    args = ap.parse_args()
    c = cases.get("dam-break-2d").at_resolution(args.l0)
    s, m, _ = c.build_parts()
    dt = m.dt
    nf = s.n_fluid
    front = pb.Probe("front", lambda st: st.position[:nf, 0].max() + 0.5 * s.l0, "m")
    r = Simulation(m, 200, [front]).run(t_end=args.t_end)
    print(r.message, f"({r.wall_seconds:.1f} s)")
    a, g, H = 0.25, 9.81, 0.5
    T = r.time * np.sqrt(2 * g / a)
    Z = r.probes["front"] / a
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    np.savetxt(out / "dam_break_front.csv", np.c_[r.time, r.probes["front"], T, Z], delimiter=",",
               header=f"t [s], front x [m], T = t sqrt(2g/a), Z = x/a  (l0 = {args.l0} m, dt = {dt} s)", comments="")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(T, Z, label=f"jaxmps, l0 = {args.l0} m")
    ax.plot(T, 1 + 2 * np.sqrt(g * H) * r.time / a, "--", label="Ritter front speed 2 sqrt(gH) (upper bound)")
    ax.set_xlabel("T = t sqrt(2g/a)"); ax.set_ylabel("Z = x / a"); ax.set_ylim(1, 4.2); ax.legend()
    fig.savefig(out / "dam_break_front.png", dpi=110)
    k = np.searchsorted(Z, [2.0, 3.0, 4.0])
    for z, i in zip((2, 3, 4), k):
        if i < len(T):
            print(f"front at Z = {z}: T = {T[i]:.2f}")
    print(f"wrote {out / 'dam_break_front.csv'} and .png")


if __name__ == "__main__":
    main()
