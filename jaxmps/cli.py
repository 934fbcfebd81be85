"""Command line: `jaxmps run NAME [-o DIR] [--quiet]`, `jaxmps cases`.

Heavy imports (jax, jax-md) happen inside the commands, so `jaxmps --help` answers at once.
Exit codes: 0 completed, 1 the run stopped (unstable, solver failure) or was interrupted,
2 bad input (reported before anything compiles).
"""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path


def _parser():
    p = argparse.ArgumentParser(prog="jaxmps", description="MPS free-surface flow solver (JAX)")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a built-in case")
    r.add_argument("case", help="built-in case name (see `jaxmps cases`)")
    r.add_argument("-o", "--output", default=None, help="output folder (default results/NAME)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    sub.add_parser("cases", help="list the built-in cases")
    return p


def _fail(msg: str) -> int:
    print(f"jaxmps: error: {msg}", file=sys.stderr)
    return 2


def cmd_cases() -> int:
    from . import cases
    for name, c in cases.CASES.items():
        print(f"{name:24s} {c.description}")
    return 0


def cmd_run(args) -> int:
    from . import cases
    try:
        case = cases.get(args.case)
        scene = case.build_scene()
        probes = case.build_probes(scene)
    except (KeyError, ValueError) as e:
        return _fail(str(e).strip("'\""))
    out = Path(args.output or f"results/{case.name}")
    out.mkdir(parents=True, exist_ok=True)

    from tqdm import tqdm

    from .io import RunWriter
    from .plots import plot_run
    from .simulate import Simulation
    from .step import Diagnostics

    scene, model, probes, excitation = case.build()
    sim = Simulation(model, case.time.chunk_steps, probes)
    path = out / "run.h5"
    writer = RunWriter(path, case, scene, [p.name for p in probes], Diagnostics._fields)
    total = case.n_steps()
    bar = tqdm(total=round(total * case.time.dt, 6), unit="s", disable=args.quiet, desc=case.name,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| t={n:.3f}/{total:.3f} s [{elapsed}<{remaining}, {postfix}]")
    state0 = case.initial_state(sim, scene)
    writer.frame(state0)
    last = {"step": 0}

    def on_chunk(state, diag, probe_values, times):
        writer.chunk(diag, probe_values, times)
        writer.frame(state)
        steps = int(state.step)
        elapsed = bar.format_dict["elapsed"]
        bar.set_postfix_str(f"{steps / elapsed if elapsed else 0.0:.0f} steps/s")
        bar.update(round((steps - last["step"]) * case.time.dt, 6))
        last["step"] = steps

    def on_term(signum, frame):
        raise KeyboardInterrupt
    old = signal.signal(signal.SIGTERM, on_term)
    try:
        result = sim.run(t_end=case.time.t_end, state=state0, excitation=excitation, on_chunk=on_chunk)
    except KeyboardInterrupt:
        bar.close()
        writer.status(-1, f"interrupted at t = {last['step'] * case.time.dt:.6g} s; completed chunks are saved")
        writer.close()
        print(f"jaxmps: interrupted; everything up to step {last['step']} is in {path}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, old)
    bar.close()
    writer.status(result.status, result.message)
    writer.close()
    pngs = plot_run(path, out)
    print(f"{case.name}: {result.message} ({int(result.state.step)} steps in {result.wall_seconds:.1f} s)")
    print(f"results: {path}")
    for p in pngs:
        print(f"plot:    {p}")
    return 0 if result.ok else 1


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "cases":
        return cmd_cases()
    return cmd_run(args)


if __name__ == "__main__":
    sys.exit(main())
