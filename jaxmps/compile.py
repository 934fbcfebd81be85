"""How jaxmps compiles: `jit` is `jax.jit` with the XLA options the MPS step runs faster under.

On the CPU, XLA hands reductions to YNNPACK ("YNN fusions"), which is much slower than XLA's own
loops on the step's reductions over short axes (the D components of a pair vector, the slots of
a neighbour row). `jit` turns them off for CPU compiles unless `ynn_fusions=True`
(`solver.cpu_ynn_fusions`); an XLA that no longer knows the option compiles without it (checked
once). Measured in benchmarks/results/compile_options.md and step_cost.md.
"""
from __future__ import annotations

import functools

import jax

# XLA's DebugOptions field and the value that selects no YNNPACK fusion kinds
CPU_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": ""}


@functools.cache
def _cpu_options_accepted() -> bool:
    try:
        jax.jit(lambda x: x + 1).lower(1.0).compile(compiler_options=CPU_OPTIONS)
        return True
    except Exception:  # an XLA without the field rejects the whole option set
        return False


def compiler_options(ynn_fusions: bool = False) -> dict:
    """The options `jit` passes for the default backend ({} off the CPU, or with YNN fusions)."""
    if not ynn_fusions and jax.default_backend() == "cpu" and _cpu_options_accepted():
        return dict(CPU_OPTIONS)
    return {}


def jit(fn, *, ynn_fusions: bool = False, **kwargs):
    """`jax.jit(fn, **kwargs)` with `compiler_options(ynn_fusions)` added (a caller's own win);
    the simulation passes its `solver.cpu_ynn_fusions`."""
    options = {**compiler_options(ynn_fusions), **kwargs.pop("compiler_options", {})}
    return jax.jit(fn, compiler_options=options or None, **kwargs)
