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
      so memory grows as n_steps / k + k states instead of n_steps (measured in
      benchmarks/gradient_cost.py), for about one extra forward pass of compute.
    segment_steps: cut the derivative's path through the state every this many steps
      (`lax.stop_gradient` of the carried state): the gradient then holds each segment's start
      as given and sees only what the parameters do within a segment. The forward values are
      unchanged. This is the truncated gradient for long horizons, where the particle
      dynamics' tangent grows by a factor e^(lambda k) over k steps (docs/calibration.md).

    Returns (final state, {probe name: (n_steps,)}, Diagnostics of (n_steps,), overflow flag)."""
    for name, v in (("checkpoint_every", checkpoint_every), ("segment_steps", segment_steps),
                    ("n_steps", n_steps)):
        if v is not None and not (isinstance(v, int) and v >= 1):
            raise ValueError(f"rollout: {name} = {v!r} must be {'None or ' if name != 'n_steps' else ''}"
                             "an integer >= 1")

    def body(carry, k):
        st, nb = carry
        if segment_steps is not None:
            cut = (k % segment_steps == 0) & (k > 0)
            st = jax.tree_util.tree_map(lambda a: jnp.where(cut, jax.lax.stop_gradient(a), a), st)
        new, nb, diag = step_fn(st, nb, params)
        return (new, nb), ({p.name: p.reading(new) for p in probes}, diag)

    def steps(carry, ks):
        return jax.lax.scan(body, carry, ks)

    ks = jnp.arange(n_steps)
    carry = (state, neighbors)
    if checkpoint_every is None or checkpoint_every >= n_steps:
        carry, out = steps(carry, ks)
    else:
        blocks, rest = divmod(n_steps, checkpoint_every)
        carry, out = jax.lax.scan(jax.checkpoint(steps), carry, ks[: blocks * checkpoint_every].reshape(blocks, -1))
        out = jax.tree_util.tree_map(lambda a: a.reshape(-1, *a.shape[2:]), out)
        if rest:
            carry, tail = steps(carry, ks[blocks * checkpoint_every:])
            out = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), out, tail)
    (state, neighbors), (readings, diags) = carry, out
    return state, readings, diags, neighbors.did_buffer_overflow
