"""Command line, entry point `jaxmps`:

    jaxmps run NAME|FILE.toml [-o DIR] [--set section.key=value ...] [--resume] [--quiet] [--no-plots]
    jaxmps cases                 the built-in cases
    jaxmps show-case NAME|FILE   a case as commented TOML, to copy and edit
    jaxmps info RUN.h5           what a run file holds
    jaxmps plot RUN.h5 [-o DIR]  probe histories, spectra, diagnostics and snapshots as PNG
    jaxmps sweep NAME|FILE --omega START:STOP:COUNT [--omega-unit omega_1|rad/s]
                 [--amplitude A,...|--kappa K,...] [-o DIR] [--set ...] [--quiet]
                 [--batch-size N] [--resume]

Heavy imports (jax, jax-md) happen inside the commands that need them, so `jaxmps --help` and
every input check answer at once. Exit codes: 0 completed, 1 the run stopped (unstable, solver
failure) or was interrupted, 2 bad input (reported before anything compiles).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

_STARTED = time.perf_counter()  # the process's start, for the time-to-first-chunk report


def _parser():
    p = argparse.ArgumentParser(prog="jaxmps", description="MPS free-surface flow solver (JAX)")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a built-in case or a case file")
    r.add_argument("case", help="built-in case name (see `jaxmps cases`) or a .toml case file")
    r.add_argument("-o", "--output", default=None, help="output folder (default results/NAME)")
    r.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="change one case field, e.g. --set scene.l0=0.01 (repeatable)")
    r.add_argument("--resume", action="store_true",
                   help="continue the stopped run in the output folder from its last completed chunk")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--no-plots", action="store_true", help="write no PNG plots (`jaxmps plot RUN.h5` makes them later)")
    w = sub.add_parser("sweep", help="run a batch of heave frequencies (and amplitudes) as one program")
    w.add_argument("case", help="built-in case name or a .toml case file (it must have heave)")
    w.add_argument("--omega", required=True, metavar="START:STOP:COUNT",
                   help="heave frequencies, evenly spaced (or a comma list)")
    w.add_argument("--omega-unit", choices=("omega_1", "rad/s"), default="omega_1",
                   help="unit of --omega: the tank's first natural frequency (default) or rad/s")
    g = w.add_mutually_exclusive_group()
    g.add_argument("--amplitude", metavar="A,...", help="heave amplitudes a_v in m (default: the case's)")
    g.add_argument("--kappa", metavar="K,...", help="heave accelerations kappa_v = a_v omega_v^2 / g")
    w.add_argument("-o", "--output", default=None, help="output folder (default results/NAME-sweep)")
    w.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.add_argument("--batch-size", type=int, default=None, metavar="N",
                   help="members per vmapped batch (default: 1 on a CPU, where a batch is slower than its "
                        "members one after another; on an accelerator as many as fit in half its free memory)")
    w.add_argument("--resume", action="store_true",
                   help="continue an interrupted sweep in the output folder (same case and members)")
    w.add_argument("--processes", type=int, default=1, metavar="P",
                   help="spread the batches over P JAX processes (run the same command once per process)")
    w.add_argument("--process-id", type=int, default=0, metavar="K", help="this process's number, 0..P-1")
    w.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="process 0's address and a free port, the same for every process (with --processes > 1)")
    ft = sub.add_parser("fit", help="fit traced parameters (surface tension first) to probe records")
    ft.add_argument("case", help="built-in case name or a .toml case file (its probes name the data's probes)")
    ft.add_argument("--data", required=True, help="probe records: CSV (t, then one column per probe) or a run.h5")
    ft.add_argument("--probe", default=None, help="which probe the data is (a CSV's single eta column), or which "
                    "probe of a run file to fit")
    ft.add_argument("--param", action="append", required=True, metavar="NAME=START",
                    help="a parameter and its start value, e.g. surface_tension=0.05 (repeatable; names as in "
                         "`fluid.surface_tension` or short)")
    ft.add_argument("--window", default=None, metavar="T0:T1", help="fit only data with T0 <= t <= T1 [s]")
    ft.add_argument("--iterations", type=int, default=40, help="optimiser iterations at most (default 40)")
    ft.add_argument("--method", choices=("gauss-newton", "adam"), default="gauss-newton",
                    help="Gauss-Newton on forward-mode Jacobians (default; few parameters) or Adam on reverse-mode "
                         "gradients")
    ft.add_argument("--fit-offset", action="store_true", help="fit each probe's offset (its reading at the model's 0)")
    ft.add_argument("--offset", action="append", default=[], metavar="PROBE=VALUE",
                    help="a known offset removed from a probe's record (its unit; repeatable)")
    ft.add_argument("--time-shift", default=None, metavar="LO:HI",
                    help="fit the record's clock less the model's within LO..HI [s]")
    ft.add_argument("--segment-steps", type=int, default=None, metavar="K",
                    help="truncate the gradient into segments of K steps (long windows; docs/calibration.md)")
    ft.add_argument("--continuation", default=None, metavar="F1[,F2...]",
                    help="fit the window's first fractions F1 < F2 < ... < 1 first, each stage from the last "
                         "(a record of many periods from a far start; docs/calibration.md)")
    ft.add_argument("--checkpoint-every", default="auto", metavar="auto|K|K1,K2",
                    help="reverse mode's checkpoint blocks (Adam): chosen for the memory there is (auto), or given")
    ft.add_argument("--memory-limit", default=None, metavar="SIZE",
                    help="memory the gradient may use, e.g. 4GB (default half the device's free memory)")
    ft.add_argument("--compile-limit", type=float, default=None, metavar="S",
                    help="refuse the fit if compiling takes longer than S seconds")
    ft.add_argument("-o", "--output", default=None, help="output folder (default results/NAME-fit)")
    ft.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ft.add_argument("--quiet", action="store_true", help="no per-iteration lines")
    sub.add_parser("cases", help="list the built-in cases")
    s = sub.add_parser("show-case", help="print a case as TOML (to copy and edit)")
    s.add_argument("case", help="built-in case name or a .toml case file")
    s.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    i = sub.add_parser("info", help="summarise a run file")
    i.add_argument("run", help="path to run.h5")
    pl = sub.add_parser("plot", help="plot a run file (PNG)")
    pl.add_argument("run", help="path to run.h5")
    pl.add_argument("-o", "--output", default=None, help="folder for the PNGs (default: beside the run file)")
    return p


class BadInput(Exception):
    pass


def _fail(msg: str) -> int:
    print(f"jaxmps: error: {msg}", file=sys.stderr)
    return 2


def resolve_case(name_or_file: str, sets=()):
    """A built-in case by name, or a case file; then the `--set` changes. Raises BadInput."""
    from . import casefile, cases
    try:
        if name_or_file.endswith(".toml") or Path(name_or_file).is_file():
            case = casefile.load(name_or_file)
        else:
            case = cases.get(name_or_file)
        return casefile.apply_sets(case, sets) if sets else case
    except KeyError as e:
        raise BadInput(str(e.args[0])) from None
    except ValueError as e:
        raise BadInput(str(e)) from None


def cmd_cases() -> int:
    from . import cases
    for name, c in cases.CASES.items():
        print(f"{name:32s} {c.description}")
    return 0


def cmd_show_case(args) -> int:
    from .casefile import dumps
    try:
        case = resolve_case(args.case, args.set)
    except BadInput as e:
        return _fail(str(e))
    sys.stdout.write(dumps(case))
    return 0


def _readable(command: str, path: Path) -> str | None:
    """Why `path` cannot be read as a run or sweep file (None: it can): missing, or held open
    by the run or sweep that writes it (HDF5 locks a file while it is written)."""
    if not path.is_file():
        return f"{command}: {str(path)!r} does not exist"
    import h5py
    try:
        h5py.File(path, "r").close()
    except OSError as e:
        if "lock" in str(e).lower():
            return (f"{command}: {str(path)!r} is open for writing (a run or sweep still going?); read it once "
                    "that run has stopped or finished")
        return f"{command}: {str(path)!r} is not an HDF5 run or sweep file ({str(e).splitlines()[0]})"
    return None


def cmd_info(args) -> int:
    path = Path(args.run)
    if (why := _readable("info", path)) is not None:
        return _fail(why)
    from .info import describe
    print("\n".join(describe(path)))
    return 0


def cmd_plot(args) -> int:
    path = Path(args.run)
    if (why := _readable("plot", path)) is not None:
        return _fail(why)
    from .plots import plot_run
    out = Path(args.output) if args.output else path.parent
    out.mkdir(parents=True, exist_ok=True)
    for p in plot_run(path, out):
        print(f"plot: {p}")
    return 0


def cmd_run(args) -> int:
    try:
        case = resolve_case(args.case, args.set)
    except BadInput as e:
        return _fail(str(e))
    out = Path(args.output or f"results/{case.name}")
    from .run_file import Interrupted, run_to_file
    try:
        report = run_to_file(case, out, resume=args.resume, quiet=args.quiet, plots=not args.no_plots,
                             started=_STARTED)
    except ValueError as e:
        return _fail(str(e))
    except Interrupted as e:
        import shlex
        sets = "".join(f" --set {shlex.quote(x)}" for x in args.set)  # a resume must name the same case
        print(f"jaxmps: {e}; continue with: jaxmps run {args.case}{sets} -o {out} --resume", file=sys.stderr)
        return 1
    result, first = report.result, report.first_chunk_seconds
    started = "" if first is None else f"; first chunk of {case.time.chunk_steps} done {first:.1f} s after start"
    print(f"{case.name}: {result.message} ({int(result.state.step) - report.start_step} steps in "
          f"{result.wall_seconds:.1f} s{started})")
    print(f"results: {report.path} (ParaView: {report.path.with_suffix('.xdmf')})")
    for p in report.plots:
        print(f"plot:    {p}")
    return 0 if result.ok else 1


def cmd_sweep(args) -> int:
    from . import distributed
    try:
        processes = distributed.check(args.coordinator, args.processes, args.process_id)
    except ValueError as e:
        return _fail(str(e))
    distributed.initialize(args.coordinator, processes)  # before JAX computes anything
    try:
        case = resolve_case(args.case, args.set)
        from .sweep_file import heave_members
        changes, kappas = heave_members(case, args.omega, args.omega_unit, args.amplitude, args.kappa)
    except (BadInput, ValueError) as e:
        return _fail(str(e))
    from .sweep_file import Interrupted, sweep_to_file
    try:
        report = sweep_to_file(case, changes, kappas, args.output or f"results/{case.name}-sweep", processes=processes,
                               resume=args.resume, quiet=args.quiet, batch_size=args.batch_size)
    except ValueError as e:
        return _fail(str(e))
    except Interrupted as e:
        print(f"jaxmps: {e}; continue with: jaxmps sweep {args.case} ... -o {e.path.parent} --resume (the same "
              "options)", file=sys.stderr)
        return 1
    result, full, summary, b = report.result, report.full, report.summary, len(kappas)
    if full is None:
        print(f"process {processes.index} of {processes.count}: its batches are in {report.path}; process 0 "
              f"gathers them into {report.final}")
        return 0
    failed = int((full.status != 0).sum())
    print(f"{case.name}: {b} members in batches of {report.batch_size}, {b - failed} completed, {failed} stopped "
          f"early ({result.batch.wall_seconds:.1f} s)")
    print(f"{'omega_v/omega_1':>15} {'a_v [m]':>9} {'kappa_v':>8} {'max wall [mm]':>13} {'response/omega_1':>16} "
          f"{'growth [1/s]':>12}  status")
    for m in range(b):
        print(f"{changes['motion.heave_omega'][m] / result.omega_1:15.3f} {changes['motion.heave_amplitude'][m]:9.4g} "
              f"{kappas[m]:8.3f} {1e3 * summary['max_wall_elevation'][m]:13.2f} "
              f"{summary['response_omega'][m]:16.3f} {summary['growth_rate'][m]:12.3f}  {full.message[m]}")
    print(f"results: {report.path}")
    for p in report.plots:
        print(f"plot:    {p}")
    return 0


def _interval(option: str, text: str | None, what: str):
    """'A:B' as two finite floats A < B, or None."""
    import math
    if not text:
        return None
    lo, _, hi = text.partition(":")
    try:
        pair = (float(lo), float(hi))
    except ValueError:
        raise BadInput(f"{option}: {text!r} must be {what}") from None
    if not (math.isfinite(pair[0]) and math.isfinite(pair[1]) and pair[1] > pair[0]):
        raise BadInput(f"{option}: {text!r} must have its first value below its second")
    return pair


def _memory(text: str | None):
    """'4GB', '500MB', '2e9' as bytes, or None."""
    import re
    if text is None:
        return None
    match = re.fullmatch(r"\s*([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*([kmgt]?b?)\s*", text.lower())
    if not match or float(match[1]) <= 0:
        raise BadInput(f"--memory-limit: {text!r} must be a positive size such as 4GB, 500MB or a number of bytes")
    return float(match[1]) * {"k": 1e3, "m": 1e6, "g": 1e9, "t": 1e12}.get(match[2][:1], 1.0)


def _checkpoints(text: str):
    if text == "auto":
        return "auto"
    if text == "none":
        return None
    try:
        levels = tuple(int(k) for k in text.split(","))
    except ValueError:
        raise BadInput(f"--checkpoint-every: {text!r} must be auto, none, K or K1,K2 (decreasing)") from None
    return levels[0] if len(levels) == 1 else levels


def cmd_fit(args) -> int:
    try:
        case = resolve_case(args.case, args.set)
        from .calibrate import parameter_starts
        parameters = parameter_starts(args.param)
        window = _interval("--window", args.window, "T0:T1 in seconds")
        time_shift = _interval("--time-shift", args.time_shift, "LO:HI in seconds")
        memory_limit = _memory(args.memory_limit)
        checkpoints = _checkpoints(args.checkpoint_every)
        offsets = {}
        for item in args.offset:
            name, eq, value = item.partition("=")
            try:
                offsets[name.strip()] = float(value)
            except ValueError:
                raise BadInput(f"--offset: {item!r} must be PROBE=VALUE with a number") from None
        if offsets and args.fit_offset:
            raise BadInput("--offset and --fit-offset: give a known offset or fit it, not both")
        offset = "fit" if args.fit_offset else (offsets or None)
        continuation = None
        if args.continuation is not None:
            try:
                continuation = tuple(float(f) for f in args.continuation.split(","))
            except ValueError:
                raise BadInput(f"--continuation: {args.continuation!r} must be fractions F1,F2,... of the window, "
                               "increasing, each in (0, 1)") from None
            from .calibrate import check_continuation
            check_continuation(continuation, None)
    except (BadInput, ValueError) as e:
        return _fail(str(e))
    if args.iterations < 1:
        return _fail(f"--iterations: {args.iterations} must be >= 1")
    from . import calibrate
    try:
        data = calibrate.load_data(args.data, args.probe)
        calibrate.check_parameters(case, parameters)  # before anything compiles: bad input answers at once
        calibrate.check_data(case, data)
        calibrate.check_options(case, data, window=window, offset=offset, time_shift=time_shift, method=args.method)
    except ValueError as e:
        return _fail(str(e))
    out = Path(args.output or f"results/{case.name}-fit")
    out.mkdir(parents=True, exist_ok=True)
    from .plots import plot_fit
    try:
        result = calibrate.fit(case, data, parameters, iterations=args.iterations, method=args.method, window=window,
                               segment_steps=args.segment_steps, checkpoint_every=checkpoints,
                               memory_limit=memory_limit, compile_limit=args.compile_limit, offset=offset,
                               time_shift=time_shift, progress=not args.quiet, continuation=continuation,
                               on_note=None if args.quiet else (lambda text: print(f"note: {text}", flush=True)))
    except ValueError as e:
        return _fail(str(e))
    except Exception as e:  # XLA failing at run time (out of memory after all): one line, not a traceback
        if type(e).__name__ != "JaxRuntimeError":
            raise
        return _fail(f"fit: {str(e).splitlines()[0][:300]}; give --memory-limit below what there is free, so "
                     "that more checkpoints are planned, or shorten the window (--window)")
    path = out / "fit.h5"
    calibrate.write(path, result, case, data)
    from .io import case_text
    (out / "fitted.toml").write_text(case_text(result.case(case)))
    pngs = plot_fit(path, out)
    print(f"{case.name}: {result.message}")
    summary = result.summary()
    for line, name in zip(summary, [*result.parameters, *[None] * len(summary)]):
        print(f"  {line}" + (f" (start {result.start[name]:.6g})" if name in result.start else ""))
    print(f"results: {path}, {out / 'fitted.toml'} (compile {result.compile_seconds:.1f} s, "
          f"total {result.wall_seconds:.1f} s)")
    for p in pngs:
        print(f"plot:    {p}")
    return 0


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    commands = {"cases": lambda a: cmd_cases(), "show-case": cmd_show_case, "info": cmd_info, "plot": cmd_plot,
                "run": cmd_run, "sweep": cmd_sweep, "fit": cmd_fit}
    return commands[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
