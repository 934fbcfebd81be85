"""A case run to a file: `run_to_file` writes run.h5 (series, frames, a restart point after every
chunk), run.xdmf and the plots, and resumes a stopped run from its restart point bit for bit.
The `jaxmps run` command is this with its arguments parsed."""
from __future__ import annotations

import time
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp

from .io import INTERRUPTED, RunWriter, restart_state
from .plots import plot_run
from .probes import AtRest
from .progress import Interrupts, Progress, StopAfterChunk
from .results import Result
from .setup import probes_at_rest
from .simulation import Simulation
from .step import Diagnostics


class RunReport(NamedTuple):
    result: Result
    path: Path  # run.h5
    plots: list  # PNG paths
    start_step: int  # the step it started (or resumed) from
    first_chunk_seconds: float | None  # from `started` to the first completed chunk


class Interrupted(Exception):
    """A run stopped by SIGINT / SIGTERM: everything up to `step` is saved in `path`."""

    def __init__(self, path, step, time_saved):
        super().__init__(f"interrupted; everything up to step {step} (t = {time_saved:.6g} s) is in {path}")
        self.path, self.step, self.time_saved = path, step, time_saved


def run_to_file(case, out, *, resume: bool = False, quiet: bool = False, plots: bool = True,
                started: float | None = None) -> RunReport:
    """Run `case` into the folder `out` (run.h5, run.xdmf, PNGs), or with `resume` continue the
    stopped run there (only time.t_end may differ). Bad input raises ValueError before anything
    compiles; an interrupt raises `Interrupted` after saving the last completed chunk."""
    out = Path(out)
    path = out / "run.h5"
    started = time.perf_counter() if started is None else started
    if resume and not path.is_file():
        raise ValueError(f"--resume: {str(path)!r} does not exist; run without --resume first")
    # built once, first: a bad scene or probe answers before anything is written; a resumed run's
    # state comes from its file, so it is not settled again
    setup = case.build(settle_start=not resume)
    out.mkdir(parents=True, exist_ok=True)
    if resume:
        writer, stored, restart = RunWriter.resume(path)
        changed = [k for k in ("scene", "fluid", "solver", "motion", "probes", "gravity", "output")
                   if getattr(stored, k) != getattr(case, k)]
        if stored.name != case.name or changed or stored.time.dt != case.time.dt:
            writer.close()
            raise ValueError(f"--resume: {str(path)!r} holds case {stored.name!r}; only time.t_end may change on "
                             f"resume (differs: {', '.join(changed) or 'name or time.dt'})")
    if resume:
        # the probes' zero as the run began: its first frame is its start (setup.probes_at_rest)
        first = AtRest(jnp.asarray(writer.f["frames/position"][0]), jnp.zeros(setup.scene.n_particles, bool))
        sim = Simulation(setup._replace(probes=probes_at_rest(case, setup.probes, first)))
        state = restart_state(restart, setup.model.solver.dtype)
        nbrs = setup.model.neighbors.restore(state.position, restart["neighbors"])
    else:
        sim = Simulation(setup)
        writer = RunWriter(path, case, setup.scene, [p.name for p in setup.probes], Diagnostics._fields,
                           terms=setup.model.terms)
        state, nbrs = setup.start, None
        writer.frame(state)

    dt, total = case.time.dt, case.n_steps()
    every = case.output.frame_every
    start = int(state.step)
    bar = Progress(case.name, total, dt, quiet, start)
    progress = {"frame_step": start, "first_chunk": None}

    def on_chunk(chunk):
        if progress["first_chunk"] is None:
            progress["first_chunk"] = time.perf_counter() - started
        writer.chunk(chunk.diagnostics, chunk.probes, chunk.time)
        steps = int(chunk.state.step)
        if every == 0 or steps % every == 0 or steps >= total:
            writer.frame(chunk.state)
            progress["frame_step"] = steps
        writer.checkpoint(chunk.state, chunk.neighbors)  # last: a resume never runs ahead of the series
        bar.advance(steps)
        interrupts.check()

    try:
        with Interrupts() as interrupts:
            result = sim.run(t_end=case.time.t_end, state=state, on_chunk=on_chunk, neighbors=nbrs)
    except (StopAfterChunk, KeyboardInterrupt):
        bar.close()
        t_saved = bar.step * dt
        writer.status(INTERRUPTED, f"interrupted at t = {t_saved:.6g} s; completed chunks are saved "
                                   "(continue with --resume)")
        writer.close()
        raise Interrupted(path, bar.step, t_saved) from None
    bar.close()
    if progress["frame_step"] != int(result.state.step):
        writer.frame(result.state)  # the last good state is always a frame
    writer.status(result.status, result.message)
    writer.close()
    pngs = plot_run(path, out) if plots else []
    return RunReport(result, path, pngs, start, progress["first_chunk"])
