"""How jaxmps compiles: `jit` is `jax.jit` with the XLA options the MPS step runs faster under.

On the CPU, XLA hands reductions to YNNPACK ("YNN fusions"). For the 2D step, whose reductions
run over short axes (the D components of a pair vector, the 85 slots of a neighbour row), that is
much slower than XLA's own loops: one step of the 2D tank at 5,328 particles took 52.0 ms with
them and 34.5 ms without, both compiled in one process and timed in turn, its neighbour rebuild
41.7 and 20.5 ms; a 3D step without a rebuild is about even, a 3D rebuild 1.8 times faster
without them, a 3D Faraday run x0.84 (benchmarks/results/compile_options.md; step_cost.md's
`XLA defaults ms` column over sizes). `jit` turns them off for CPU compiles unless
`ynn_fusions=True` (`solver.cpu_ynn_fusions`). An XLA that no longer knows the option compiles
without it (checked once).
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
