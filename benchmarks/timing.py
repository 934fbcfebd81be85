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


def paired(fns: dict, repeats):
    """Median seconds per call of each fn() in `fns`, the calls taken in turn (one of each per
    round, after one warm-up call each): variants timed this way see the same machine load, which
    on a shared machine moves absolute times by tens of per cent between minutes."""
    for fn in fns.values():
        jax.block_until_ready(fn())
    runs = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            runs[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in runs.items()}
