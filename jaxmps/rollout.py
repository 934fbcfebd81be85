"""`rollout`: n steps as one pure function, for `jax.grad`, `jax.jvp`, `jax.vmap` and `jax.jit`."""
from __future__ import annotations

import jax
import jax.numpy as jnp


def rollout(step_fn, probes, state, neighbors, params, n_steps: int, *, checkpoint_every: int | None = None,
            segment_steps: int | None = None):
    """`n_steps` steps of `step_fn` (`step.stepper`) from `state` with `params`: jit-able and
    differentiable through the scan and, by its adjoint, through the pressure solve. No host
    checks happen inside: give it a neighbour list with head-room (`neighbors.allocate(model,
    state, headroom)`) and look at the returned overflow flag and diagnostics. `state` carries
    what the step carries (a state from `init_fn`, a run's result, or `step.with_carried`).

    checkpoint_every: rematerialise in blocks of this many steps (`jax.checkpoint` on each
      block): reverse mode then stores one state per block and recomputes the block's steps,
      so memory grows as n_steps / k states + k steps' residuals instead of n_steps steps'
      residuals (measured in benchmarks/gradient_cost.py), for about one extra forward pass of
      compute. A decreasing tuple (k1, k2, ...) nests the blocks:
      blocks of k1 steps made of checkpointed blocks of k2, for one more forward pass per level
      (`gradient_memory.plan` picks them for a memory budget).
    segment_steps: cut the derivative's path through the state every this many steps
      (`lax.stop_gradient` of the carried state): the gradient then holds each segment's start
      as given and sees only what the parameters do within a segment. The forward values are
      unchanged. This is the truncated gradient for long horizons, where the particle
      dynamics' tangent grows by a factor e^(lambda k) over k steps (docs/calibration.md).

    Returns (final state, {probe name: (n_steps,)}, Diagnostics of (n_steps,), overflow flag)."""
    for name, v in (("segment_steps", segment_steps), ("n_steps", n_steps)):
        if v is not None and not (isinstance(v, int) and v >= 1):
            raise ValueError(f"rollout: {name} = {v!r} must be {'None or ' if name != 'n_steps' else ''}"
                             "an integer >= 1")
    checkpoint_levels(checkpoint_every)

    def body(carry, k):
        st, nb = carry
        if segment_steps is not None:
            cut = (k % segment_steps == 0) & (k > 0)
            st = jax.tree_util.tree_map(lambda a: jnp.where(cut, jax.lax.stop_gradient(a), a), st)
        new, nb, diag = step_fn(st, nb, params)
        return (new, nb), ({p.name: p.reading(new) for p in probes}, diag)

    def steps(carry, ks):
        return jax.lax.scan(body, carry, ks)

    def blocks_of(levels):
        """The steps `ks` in checkpointed blocks of levels[0] steps, each block in blocks of
        levels[1], and so on; the steps after the last whole block run in the next level's blocks."""
        def run(carry, ks):
            if not levels:
                return steps(carry, ks)
            k, inner = levels[0], blocks_of(levels[1:])
            if k >= ks.shape[0]:
                return inner(carry, ks)
            blocks, rest = divmod(ks.shape[0], k)
            carry, out = jax.lax.scan(jax.checkpoint(inner), carry, ks[: blocks * k].reshape(blocks, k))
            out = jax.tree_util.tree_map(lambda a: a.reshape(-1, *a.shape[2:]), out)
            if rest:
                carry, tail = inner(carry, ks[blocks * k:])
                out = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), out, tail)
            return carry, out
        return run

    levels = checkpoint_levels(checkpoint_every)
    carry, out = blocks_of(levels)((state, neighbors), jnp.arange(n_steps))
    (state, neighbors), (readings, diags) = carry, out
    return state, readings, diags, neighbors.did_buffer_overflow


def checkpoint_levels(checkpoint_every) -> tuple:
    """`checkpoint_every` (None, an int, or a decreasing tuple of ints) as a tuple of block lengths."""
    if checkpoint_every is None:
        return ()
    levels = tuple(checkpoint_every) if isinstance(checkpoint_every, (tuple, list)) else (checkpoint_every,)
    if not levels or not all(isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in levels) \
            or any(a <= b for a, b in zip(levels, levels[1:])):
        raise ValueError(f"rollout: checkpoint_every = {checkpoint_every!r} must be None, an integer >= 1, or a "
                         "decreasing tuple of them (nested blocks)")
    return levels
