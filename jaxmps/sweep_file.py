"""A sweep run to a file: `sweep_to_file` writes sweep.h5 (members, per-member series, status,
summary) batch by batch, resumes an interrupted sweep from its completed batches, gathers the
part files of a sweep spread over several JAX processes, and plots. `jaxmps sweep` is this with
its arguments parsed."""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from . import distributed, sweep
from .io import INTERRUPTED, SweepWriter
from .plots import plot_sweep
from .progress import Interrupts, Progress, StopAfterChunk
from .step import Diagnostics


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
    scene = case.build_scene()
    model, probes = case.build_model(scene), case.build_probes(scene)
    sweep.members(case, model, changes)  # every member checked before anything compiles
    if batch_size is not None and batch_size < 1:
        raise ValueError(f"--batch-size: {batch_size} must be an integer >= 1")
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
            result = sweep.run(case, changes, on_chunk=on_chunk, batch_size=batch_size,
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
