"""Sweep members against their separate runs: how far round-off grows, by scheme.

    .venv/bin/python benchmarks/sweep_equality.py [--t-end 0.5] [--l0 0.02] [--quick]

The default case (faraday-validation-probe-2d, settled 2 s from its lattice) in float64 with the
pressure solved to 1e-12, two members (heave at 2.0 and 2.1 omega_1) run as one vmapped batch
(`sweep.run`, batch_size 2) and each again alone (`Case.run`): equal in exact arithmetic, and
equal in floating point wherever vmap keeps the order of every sum. Beside it, the first member
run again from its settled state with the fluid positions moved by a random 1e-14 l0 ("nudged"):
two runs that part by round-off, and what the step does with round-off is what that measures
(an unstable step at rest amplifies it every step, a stable one keeps it near the floor). Per
scheme and pair: the largest difference of the wave probes (m) and of the wall pressure (over
its own largest value) up to each mark, and the first step at which a wave probe differs by
more than 1e-9 m. `--quick`: l0 = 0.04 m, 0.2 s.
Writes benchmarks/results/sweep_equality.md.
"""
from __future__ import annotations

import argparse
import datetime
import pathlib
import platform
import time

import jax
import numpy as np

from jaxmps.linearise import nudged

from jaxmps import casefile, cases, sweep, theory

HERE = pathlib.Path(__file__).parent
SCHEMES = ("paper", "stable")
W1 = theory.omega_n(1, 1.0, 0.2)
OMEGAS = (2.0 * W1, 2.1 * W1)
WAVE_PROBES = ("probe-1-column", "side-column")
THRESHOLD_M = 1e-9
NUDGE = 1e-14


def compare(scheme, l0, t_end):
    """(fluid particles, a row per pair compared, seconds) for one scheme."""
    case = casefile.apply_sets(cases.get("faraday-validation-probe-2d").at_resolution(l0),
                               [f'solver.method.scheme="{scheme}"', 'solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-12"])
    t0 = time.perf_counter()
    batch = sweep.run(case, {"motion.heave_omega": list(OMEGAS)}, t_end=t_end, sharding=None, batch_size=2).batch
    rows = []
    for m, omega in enumerate(OMEGAS):
        member = case.override({"motion.heave_omega": omega})
        alone = member.run(t_end)
        others = [("batch", batch.ok[m], batch.message[m], {k: v[m] for k, v in batch.probes.items()})]
        if m == 0:
            nudged = run_nudged(member, t_end)
            others.append(("nudged", nudged.ok, nudged.message, nudged.probes))
        for against, ok, message, probes in others:
            if not (alone.ok and ok):
                rows.append(dict(member=m, against=against, failed=f"alone: {alone.message}; {against}: {message}"))
                continue
            rows.append(dict(member=m, omega=omega, against=against, **differences(alone, probes)))
    return case.build_scene().n_fluid, rows, time.perf_counter() - t0


def run_nudged(case, t_end):
    """The run alone from its settled state, nudged."""
    from jaxmps.simulation import Simulation
    setup = case.build()
    scene, model, probes = setup.scene, setup.model, setup.probes
    sim = Simulation(setup, case.time.chunk_steps)
    return sim.run(t_end=t_end, state=nudged(setup.start, scene))


def differences(alone, probes):
    t = np.asarray(alone.time)
    wave = np.max([np.abs(np.asarray(alone.probes[k]) - np.asarray(probes[k])) for k in WAVE_PROBES], axis=0)
    p_alone = np.asarray(alone.probes["wall-pressure"])
    dp = np.abs(p_alone - np.asarray(probes["wall-pressure"])) / np.max(np.abs(p_alone))
    over = np.nonzero(wave > THRESHOLD_M)[0]
    return dict(t=t, wave=wave, dp=dp, first=int(over[0]) + 1 if len(over) else None, steps=len(t))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(HERE / "results" / "sweep_equality.md"))
    args = ap.parse_args()
    l0, t_end = (0.04, 0.2) if args.quick else (args.l0, args.t_end)
    marks = [x for x in (0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0) if x < t_end] + [t_end]
    head = ("| scheme | member (omega_v / omega_1) | against | " + " | ".join(f"wave dm at {x:g} s" for x in marks) + " | "
            + " | ".join(f"wall dp / max at {x:g} s" for x in marks) + f" | first step > {THRESHOLD_M:g} m |")
    lines = [head, "|---|---|---|" + "---|" * (2 * len(marks) + 1)]
    started = time.perf_counter()
    particles = {}
    for scheme in SCHEMES:
        particles[scheme], rows, seconds = compare(scheme, l0, t_end)
        print(f"{scheme}: {seconds:.0f} s")
        for r in rows:
            if "failed" in r:
                lines.append(f"| {scheme} | {r['member']} | {r['against']} | failed: {r['failed']} |")
                continue
            upto = [np.max(r["wave"][r["t"] <= x + 1e-9]) for x in marks]
            dps = [np.max(r["dp"][r["t"] <= x + 1e-9]) for x in marks]
            first = "none" if r["first"] is None else f"{r['first']} of {r['steps']}"
            lines.append(f"| {scheme} | {r['omega'] / W1:.1f} | {r['against']} | " + " | ".join(f"{v:.1e}" for v in upto) + " | "
                         + " | ".join(f"{v:.1e}" for v in dps) + f" | {first} |")
    device = f"{jax.devices()[0].device_kind} ({platform.processor() or platform.machine()}), jax {jax.__version__}"
    cmd = "benchmarks/sweep_equality.py" + (" --quick" if args.quick else f" --t-end {t_end:g} --l0 {l0:g}")
    text = ["# Sweep members against their separate runs (float64, cg_tol 1e-12)", "",
            f"Measured by `{cmd}` on {device}, {datetime.date.today()}, {time.perf_counter() - started:.0f} s.",
            f"faraday-validation-probe-2d at l0 = {l0:g} m ("
            + ", ".join(f"{k}: {v} fluid particles" for k, v in particles.items()) + f"), settled 2 s, then "
            f"{t_end:g} s; two members in one vmapped batch (\"batch\") and the first member nudged by "
            f"{NUDGE:g} l0 (\"nudged\"), each against the run alone. The largest difference "
            "up to each time: the wave-column probes (m) and the wall pressure over its own largest value.", "",
            *lines, ""]
    pathlib.Path(args.out).write_text("\n".join(text))
    print("\n".join(text))


if __name__ == "__main__":
    main()
