"""A sweep run to a file: `sweep_to_file` writes sweep.h5 (members, per-member series, status,
summary) batch by batch, resumes an interrupted sweep from its completed batches, gathers the
part files of a sweep spread over several JAX processes, and plots. `jaxmps sweep` is this with
its arguments parsed."""
from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

from . import distributed, sweep
from .io import INTERRUPTED, SweepWriter
from .plots import plot_sweep
from .progress import Interrupts, Progress, StopAfterChunk
from .step import Diagnostics
from .theory import amplitude_from_kappa, omega_n


def _numbers(text: str, field: str):
    """START:STOP:COUNT (evenly spaced, both ends included) or a comma list, all finite."""
    try:
        if ":" in text:
            start, stop, count = text.split(":")
            count = int(count)
            if count < 1:
                raise ValueError
            start, stop = float(start), float(stop)
            values = [start] if count == 1 else [start + (stop - start) * i / (count - 1) for i in range(count)]
        else:
            values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{field}: {text!r} must be START:STOP:COUNT (COUNT >= 1) or a comma list of numbers") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{field}: {text!r} must give at least one finite number")
    if any(v <= 0 for v in values):
        raise ValueError(f"{field}: {text!r} has values <= 0; frequencies and amplitudes must be positive")
    return values


def heave_members(case, omega: str, omega_unit: str = "omega_1", amplitude: str | None = None,
                  kappa: str | None = None):
    """The (omega_v, a_v) grid of a heave sweep as `jaxmps sweep` takes it (`omega`
    START:STOP:COUNT or a comma list, in units of omega_1 or rad/s; amplitudes a_v in m or
    accelerations kappa_v), with kappa_v beside it: ({field: values}, kappas)."""
    if case.scene.type != "tank":
        raise ValueError(f"sweep: scene.type {case.scene.type!r}: a heave sweep needs a tank")
    if case.motion.heave_amplitude <= 0:
        raise ValueError("sweep: the case has no heave (motion.heave_amplitude = 0); give it one, e.g. "
                       "--set motion.heave_amplitude=0.01 --set motion.heave_omega=8")
    w1 = omega_n(1, case.scene.tank[0], case.scene.depth, case.gravity)
    omegas = [w * (w1 if omega_unit == "omega_1" else 1.0) for w in _numbers(omega, "--omega")]
    if kappa:
        pairs = [(w, amplitude_from_kappa(k, w, case.gravity), k) for w in omegas for k in _numbers(kappa, "--kappa")]
    else:
        amps = _numbers(amplitude, "--amplitude") if amplitude else [case.motion.heave_amplitude]
        pairs = [(w, a, a * w * w / case.gravity) for w in omegas for a in amps]
    return ({"motion.heave_omega": [p[0] for p in pairs], "motion.heave_amplitude": [p[1] for p in pairs]},
            [p[2] for p in pairs])


class SweepReport(NamedTuple):
    result: sweep.SweepResult  # this process's batches
    full: object  # every member's BatchResult (earlier runs' batches included); None on process k > 0
    summary: dict | None
    path: Path  # the file this process wrote
    final: Path  # sweep.h5 (process 0 gathers the parts into it)
    batch_size: int
    plots: list


class Interrupted(Exception):
    """A sweep stopped by SIGINT / SIGTERM: the completed batches and chunks are in `path`."""

    def __init__(self, path):
        super().__init__(f"interrupted; completed batches are in {path}")
        self.path = path


def sweep_to_file(case, changes: dict, kappas, out, *, processes, resume: bool = False, quiet: bool = False,
                  batch_size: int | None = None) -> SweepReport:
    """Sweep the members `changes` ({"motion.heave_omega": [...], ...}, with their kappa_v) of
    `case` into the folder `out`. Bad input raises ValueError before anything compiles."""
    sweep.check_members(case, changes)  # every member checked before anything is built
    if batch_size is not None and batch_size < 1:
        raise ValueError(f"--batch-size: {batch_size} must be an integer >= 1")
    setup = case.build()  # once: scene, model, probes and the settled start the members share
    scene, model, probes = setup.scene, setup.model, setup.probes
    out = Path(out)
    final = out / "sweep.h5"
    # with several processes each writes its own batches to its own part file
    path = final if processes.count == 1 else out / distributed.part_name(processes)
    values = {**changes, "kappa_v": kappas}
    b = len(kappas)

    def new_writer(at, batch_size):
        return SweepWriter(at, case, values, [p.name for p in probes], Diagnostics._fields, model.terms,
                           n_steps=case.n_steps(), batch_size=batch_size)

    if resume:
        writer = SweepWriter.resume(path, case, values)
        batch_size = writer.batch_size
    else:
        out.mkdir(parents=True, exist_ok=True)
        batch_size = batch_size or sweep.default_batch_size(scene, model.solver, b)
        writer = new_writer(path, batch_size)
    dt, total = case.time.dt, case.n_steps()
    bar = Progress(f"{case.name} x {b}", total, dt, quiet, members=b)

    def on_chunk(chunk):
        writer.chunk(chunk)
        bar.advance(int(max(chunk.state.step)))
        interrupts.check()

    try:
        with Interrupts() as interrupts:
            # a batch finished before, or another process's (batch k runs on process k mod P)
            result = sweep.run(setup, changes, on_chunk=on_chunk, batch_size=batch_size,
                               skip=lambda part: writer.done(part) or not processes.owns(part.start // batch_size),
                               on_batch=writer.batch_done)
    except (StopAfterChunk, KeyboardInterrupt):
        bar.close()
        writer.f.attrs["status_code"] = INTERRUPTED
        writer.f.attrs["status_message"] = "interrupted; completed batches and chunks are saved (continue with --resume)"
        writer.close()
        raise Interrupted(path) from None
    bar.close()
    if processes.count > 1:
        writer.close()
        distributed.barrier("jaxmps-sweep-batches-done", processes)
        if processes.index != 0:
            return SweepReport(result, None, None, path, final, batch_size, [])
        writer = new_writer(final, batch_size)
        parts = [out / distributed.part_name(distributed.Processes(processes.count, k)) for k in range(processes.count)]
        for part in parts:
            writer.gather(part)
        for part in parts:
            part.unlink()
        path = final
    full = writer.batch_result()  # every member, the batches of an earlier run included
    summary = sweep.summarise(case, full, result.omega_1)
    failed = int((full.status != 0).sum())
    writer.finish(summary, result.omega_1, 0, f"completed; {b - failed} of {b} members ran to the end")
    writer.close()
    pngs = plot_sweep(path, out)
    return SweepReport(result, full, summary, path, final, batch_size, pngs)
