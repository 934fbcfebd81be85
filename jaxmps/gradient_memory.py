"""What reverse mode through a rollout keeps in memory, and the rematerialisation that holds it
within a budget, found before anything compiles.

    plan = gradient_plan(sim, n_steps)                    # refuses (ValueError) what cannot fit
    grad = jax.grad(lambda p: loss(sim.rollout(p, n_steps, checkpoint_every=plan.checkpoint_every)))

Reverse mode through `lax.scan` stores, for every step, the values its backward pass reads
(the step's residuals: neighbour-pair arrays, the pressure solve's, ...), so a window of n steps
needs n R bytes. Checkpointed blocks of k steps (`rollout`'s `checkpoint_every`) keep one carry
C (state and neighbour list) per block and the residuals of one block while it is recomputed:
n C / k + k R; nesting d levels (k1 > k2 > ... > kd) gives n C / k1 + k1 C / k2 + ... + kd R,
each level one more forward pass of compute. R and C come from `jax.eval_shape` of one step's
VJP: a trace, no compile (measured within 1.1-1.2x of XLA's reported temporaries: tests/
test_calibrate.py)."""
from __future__ import annotations

import math
import os
from typing import NamedTuple

import jax
import numpy as np

from . import params as pm
from .neighbors import allocate
from .rollout import checkpoint_levels
from .step import with_carried

MAX_LEVELS = 3  # nesting deeper than this costs more recompute than a user would wait for


class GradientPlan(NamedTuple):
    """The rematerialisation chosen for a gradient over `n_steps`, and why."""

    n_steps: int
    checkpoint_every: object  # None, an int or a decreasing tuple: `rollout`'s argument
    estimate_bytes: float  # what reverse mode is estimated to hold at its peak
    budget_bytes: float  # what it may hold (half the device's free memory, or the user's limit)
    step_bytes: float  # R: the residuals reverse mode keeps of one step
    carry_bytes: float  # C: one state and neighbour list

    def describe(self) -> str:
        how = ("no checkpoints" if self.checkpoint_every is None else
               f"checkpoints every {self.checkpoint_every} steps")
        return (f"gradient over {self.n_steps} steps: about {size(self.estimate_bytes)} with {how} "
                f"(budget {size(self.budget_bytes)}; one step keeps {size(self.step_bytes)})")


def size(n: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def free_memory(device=None) -> float:
    """Bytes free on `device` (default the first): an accelerator's limit less what is in use, a
    CPU's the host's available memory (MemAvailable)."""
    device = device or jax.devices()[0]
    if device.platform != "cpu":
        stats = device.memory_stats() or {}
        if "bytes_limit" in stats:
            return float(stats["bytes_limit"] - stats.get("bytes_in_use", 0))
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def _bytes(tree) -> float:
    return float(sum(np.prod(leaf.shape) * leaf.dtype.itemsize for leaf in jax.tree_util.tree_leaves(tree)
                     if hasattr(leaf, "shape")))


def step_costs(sim) -> tuple[float, float]:
    """(R, C): the bytes one step's VJP keeps (its residuals) and the bytes of its carry."""
    state = with_carried(sim.model, sim.initial_state())
    neighbors = allocate(sim.model, state, headroom=64)
    params = pm.as_arrays(sim.params(), sim.model.solver.dtype)

    def one(carry, params):
        new, nbrs, _ = sim.step_fn(carry[0], carry[1], params)
        return new, nbrs

    pullback = jax.eval_shape(lambda c, p: jax.vjp(one, c, p)[1], (state, neighbors), params)
    return _bytes(pullback), _bytes((state, neighbors))


def estimate(n_steps: int, checkpoint_every, step_bytes: float, carry_bytes: float) -> float:
    """Peak bytes of reverse mode over `n_steps` with `checkpoint_every` (the formula above, plus
    one step's working set)."""
    levels = [k for k in checkpoint_levels(checkpoint_every) if k < n_steps]
    blocks, total = n_steps, 0.0
    for k in levels:
        total += math.ceil(blocks / k) * carry_bytes
        blocks = k
    return total + blocks * step_bytes + step_bytes + carry_bytes


def _levels(n_steps: int, depth: int, R: float, C: float):
    """The d block lengths that make the d + 1 terms of the estimate equal, as integers."""
    if depth == 0:
        return None
    x = (n_steps * C**depth * R) ** (1.0 / (depth + 1))  # each term's bytes at the optimum
    ks = [max(1, round(x / R))]
    for _ in range(depth - 1):
        ks.append(max(ks[-1] + 1, round(ks[-1] * x / C)))
    levels = tuple(k for k in reversed(ks) if k < n_steps)
    levels = tuple(sorted(set(levels), reverse=True))
    return (levels[0] if len(levels) == 1 else levels) if levels else None


def plan(sim, n_steps: int, *, memory_limit: float | None = None, checkpoint_every="auto",
         what: str = "gradient") -> GradientPlan:
    """The rematerialisation for reverse mode over `n_steps` of `sim` within `memory_limit` bytes
    (default half the device's free memory): no checkpoints where they fit, else the fewest
    nested levels that do. `checkpoint_every` given (not "auto") is checked, not chosen. Raises
    ValueError, naming the window, the estimate and what to change, where nothing fits."""
    budget = 0.5 * free_memory() if memory_limit is None else float(memory_limit)
    if not budget > 0:
        raise ValueError(f"{what}: memory_limit = {memory_limit!r} must be a positive number of bytes")
    R, C = step_costs(sim)
    if checkpoint_every != "auto":
        need = estimate(n_steps, checkpoint_every, R, C)
        if need > budget:
            raise ValueError(f"{what}: the gradient over {n_steps} steps with checkpoint_every = {checkpoint_every!r} "
                             f"needs about {size(need)}, more than the budget of {size(budget)}: leave "
                             "checkpoint_every to be chosen ('auto'), or shorten the window")
        return GradientPlan(n_steps, checkpoint_every, need, budget, R, C)
    for depth in range(MAX_LEVELS + 1):
        levels = _levels(n_steps, depth, R, C)
        need = estimate(n_steps, levels, R, C)
        if need <= budget:
            return GradientPlan(n_steps, levels, need, budget, R, C)
    source = "half the device's free memory" if memory_limit is None else "memory_limit"
    raise ValueError(f"{what}: the gradient over {n_steps} steps needs about {size(need)} even with nested checkpoints "
                     f"{levels} (one step alone keeps {size(R)}, a state {size(C)}), more than {size(budget)} "
                     f"({source}); shorten the window, coarsen the scene (a larger l0), or free memory")
