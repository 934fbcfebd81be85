"""Sweeps over several JAX processes (one per host or device), on `jax.distributed`.

Every process runs the same command with its own `process_id`. The sweep's batches are dealt
round-robin: batch k runs on process k mod count, on that process's local devices; each process
writes only its own batches, to its own part file beside the sweep file, and after a barrier
process 0 gathers the finished members into the one sweep file. A member's run does not depend
on which batch or process it ran in, so the result equals a single-process sweep.
Without an accelerator the processes talk over JAX's CPU collectives (gloo).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
from jax.experimental import multihost_utils


class Processes(NamedTuple):
    """Which share of a sweep this process runs."""

    count: int = 1
    index: int = 0

    def owns(self, batch: int) -> bool:
        """Whether batch number `batch` (0, 1, ...) runs here."""
        return batch % self.count == self.index


def check(coordinator: str | None, count: int, index: int) -> Processes:
    """The processes of a command line, checked before anything starts (ValueError naming the
    option, its value and what is allowed)."""
    if not (isinstance(count, int) and count >= 1):
        raise ValueError(f"--processes: {count!r} must be an integer >= 1")
    if not (isinstance(index, int) and 0 <= index < count):
        raise ValueError(f"--process-id: {index!r} must be an integer in [0, {count - 1}] (--processes {count})")
    if count > 1:
        host, _, port = (coordinator or "").rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--coordinator: {coordinator!r} must be HOST:PORT (process 0's address, the same "
                             "for every process) when --processes > 1")
    return Processes(count, index)


def initialize(coordinator: str, processes: Processes) -> None:
    """Join the processes (blocks until all have joined)."""
    if processes.count == 1:
        return
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator, num_processes=processes.count, process_id=processes.index)


def barrier(name: str, processes: Processes) -> None:
    """Wait until every process has reached the barrier `name`."""
    if processes.count == 1:
        return
    multihost_utils.sync_global_devices(name)


def part_name(processes: Processes) -> str:
    """The part file this process writes, beside the sweep file."""
    return f"sweep.process-{processes.index}-of-{processes.count}.h5"
