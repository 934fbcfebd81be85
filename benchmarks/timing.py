"""The timing rule every benchmark here follows: one warm-up call (its excess over a run is the
compile time), then the median of `repeats` calls, each waited for with block_until_ready."""
from __future__ import annotations

import statistics
import time

import jax


def timed(fn, repeats):
    """(median seconds per call after warm-up, compile seconds) of fn()."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        runs.append(time.perf_counter() - t0)
    med = statistics.median(runs)
    return med, max(first - med, 0.0)
