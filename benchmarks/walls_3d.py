"""3D waves and a 3D dam break on both wall models: wall particles and walls as planes.

    .venv/bin/python benchmarks/walls_3d.py [--l0 0.04] [--dam-l0 0.02] [--only free-decay|dam-break]
        [--walls planes particles]

- free-decay-3d (a 5 mm mode-(1,0) wave released in the paper's 1 m x 1 m tank, h = 0.2 m, settled
  2 s as the case says) at each `--l0`, dt scaled with it, three periods: the period from the
  least-squares sinusoid of the side column (`analysis.fitted_frequency`) against linear theory,
  and the envelope's decay rate over the record after its first period against Lamb's viscous
  estimate (`theory.viscous_damping`).
- dam-break-3d (the 2D dam break's column extruded across a 0.1 m box) at `--dam-l0` against the
  2D case at the same l0 on the same wall model (2D on the square lattice, as the 3D case is, for
  both wall models): the surge front (the foremost fluid particle
  plus half a spacing) over the column width a, at T = t sqrt(2 g / a) up to 3.2, rms of
  Z_3D / Z_2D - 1 over T in [0.5, 3.2]; whether any particle left the box at any step (the
  run's extreme coordinates); the right wall's pressure probe before the surge (it must read 0).
Writes benchmarks/results/walls_3d.md.
"""
from __future__ import annotations

import argparse
import datetime
import math
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxmps import analysis, casefile, cases, theory  # noqa: E402
from jaxmps import probes as pb  # noqa: E402
from jaxmps.simulation import Simulation  # noqa: E402

G = 9.81
WALLS = ("particles", "planes")


def run(case, t_end, extra=()):
    setup = case.build()
    nf = setup.scene.n_fluid
    sim = Simulation(setup, case.time.chunk_steps, [*setup.probes, *(p(setup.scene, nf) for p in extra)])
    marks = []
    t0 = time.perf_counter()
    r = sim.run(t_end=t_end, state=setup.start, on_chunk=lambda c: marks.append(time.perf_counter()))
    total = time.perf_counter() - t0
    ms = 1e3 * float(np.median(np.diff(marks))) / case.time.chunk_steps if len(marks) > 1 else float("nan")
    return setup, r, ms, total


def free_decay(l0, walls):
    case = casefile.apply_sets(cases.get("free-decay-3d").at_resolution(l0), [f'scene.walls="{walls}"'])
    B, h, nu = case.scene.tank[0], case.scene.depth, case.fluid.viscosity
    w1 = theory.omega_n(1, B, h)
    period = 2 * math.pi / w1
    setup, r, ms, total = run(case, 3 * period)
    if not r.ok:
        return f"| {l0} | {walls} | {setup.scene.n_fluid} / {setup.scene.n_particles} | stopped: {r.message} | | | | | |"
    t, eta = r.time, r.probes["side-column"]
    fitted = 2 * math.pi / analysis.fitted_frequency(t, eta, w1)
    damping = -analysis.envelope_growth_rate(t, eta, (period, t[-1]))
    lamb = theory.viscous_damping(1, B, h, nu)
    return (f"| {l0} | {walls} | {setup.scene.n_fluid} / {setup.scene.n_particles} | {fitted:.4f} | {period:.4f} | "
            f"{100 * (fitted / period - 1):+.2f} | {damping:.4f} ({damping / lamb:.0f} x Lamb's {lamb:.4f}) | "
            f"{ms:.1f} | {total:.0f} |")


def _front(scene, nf):
    return pb.Probe("front", lambda st: st.position[:nf, 0].max() + 0.5 * scene.l0, "m")


def _lowest(scene, nf):
    return pb.Probe("lowest", lambda st: jnp.min(st.position[:nf]), "m")


def _highest(scene, nf):
    size = jnp.asarray(np.asarray(scene.domain_hi) - np.asarray(scene.domain_lo))
    return pb.Probe("beyond", lambda st: jnp.max(st.position[:nf] - jnp.asarray(scene.domain_lo) - size), "m")


def dam_break(l0, walls):
    out = {}
    for name in ("dam-break-2d", "dam-break-3d"):
        # the 2D case on the square lattice too (the 3D case's), for both wall models
        case = casefile.apply_sets(cases.get(name), [f'scene.walls="{walls}"', 'solver.method.packing="square"',
                                                     f"scene.l0={l0}", f"time.dt={2.5e-4 * l0 / 0.01}"])
        a = case.scene.blocks[0][1][0]
        t_end = 3.2 / math.sqrt(2 * G / a)
        setup, r, ms, total = run(case, t_end, [_front, _lowest, _highest] if walls == "planes" else [_front])
        out[name] = (setup, r, ms, total, a)
    (s2, r2, _, _, a), (s3, r3, ms, total, _) = out["dam-break-2d"], out["dam-break-3d"]
    if not (r2.ok and r3.ok):
        return f"| {l0} | {walls} | | stopped: {r2.message} / {r3.message} | | | | |"
    T2, Z2 = r2.time * math.sqrt(2 * G / a), r2.probes["front"] / a
    T3, Z3 = r3.time * math.sqrt(2 * G / a), r3.probes["front"] / a
    keep = (T3 >= 0.5) & (T3 <= 3.2)
    rms = float(np.sqrt(np.mean((Z3[keep] / np.interp(T3[keep], T2, Z2) - 1) ** 2)))
    p = np.asarray(r3.probes["right-wall-pressure"])
    arrive = T3[np.argmax(Z3 >= 1.0 / a * 0.999)] if np.any(Z3 >= 0.999 / a) else float("nan")
    dry = p[T3 < 0.8 * arrive].max() if np.isfinite(arrive) else p.max()
    if walls == "planes":
        inside = f"lowest {1e3 * float(np.min(r3.probes['lowest'])):.2f} mm, beyond {1e3 * float(np.max(r3.probes['beyond'])):.2f} mm"
    else:
        inside = "(wall particles: the fluid's region includes the wall layers)"
    return (f"| {l0} | {walls} | {s3.scene.n_fluid} / {s3.scene.n_particles} | {100 * rms:.2f} | {arrive:.2f} | "
            f"{dry:.1f} | {inside} | {ms:.1f} | {total:.0f} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--l0", type=float, nargs="+", default=[0.04])
    ap.add_argument("--dam-l0", type=float, nargs="+", default=[0.02])
    ap.add_argument("--only", choices=["free-decay", "dam-break"])
    ap.add_argument("--walls", nargs="+", choices=WALLS, default=list(WALLS), help="the wall models to run")
    ap.add_argument("--out", default=str(HERE / "results" / "walls_3d.md"))
    a = ap.parse_args()
    lines = ["# 3D waves and a 3D dam break on both wall models (float32, CPU)", "",
             f"Made by `.venv/bin/python benchmarks/walls_3d.py {' '.join(sys.argv[1:])}` on {datetime.date.today()}, "
             f"{platform.machine()}, Python {platform.python_version()}. What each column is: the docstring of "
             "benchmarks/walls_3d.py; ms per step: the median chunk's, `s`: the run's wall time with compile.", ""]
    def section(title, header, l0s, measure):
        nonlocal lines
        lines += [title, "", header, "|" + "---|" * header.count(" | ") + "---|"]
        for l0 in l0s:
            for walls in a.walls:
                lines.append(measure(l0, walls))
                print(lines[-1], flush=True)
        lines.append("")

    if a.only != "dam-break":
        section("## free-decay-3d: mode (1,0), 5 mm, three periods",
                "| l0 m | walls | fluid / particles | period s | theory s | error % | damping 1/s | ms per step | s |",
                a.l0, free_decay)
    if a.only != "free-decay":
        section("## dam-break-3d against dam-break-2d at the same l0 and walls",
                "| l0 m | walls | 3D fluid / particles | front rms vs 2D % | surge reaches the wall at T | "
                "wall pressure before 0.8 of that, max Pa | inside the box | ms per step | s |", a.dam_l0, dam_break)
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("wrote", a.out)


if __name__ == "__main__":
    main()
