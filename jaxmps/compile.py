"""How jaxmps compiles: `jit` is `jax.jit` with the XLA options the MPS step runs faster under.

On the CPU, XLA hands reductions to YNNPACK ("YNN fusions"), which is much slower than XLA's own
loops on the step's reductions over short axes (the D components of a pair vector, the slots of
a neighbour row). `jit` turns them off for CPU compiles unless `ynn_fusions=True`
(`solver.compile.cpu_ynn_fusions`); an XLA that no longer knows the option compiles without it (checked
once). Measured in benchmarks/results/compile_options.md and step_cost.md.

`use_persistent_cache` keeps compiled programs between processes (JAX's persistent compilation
cache) in ~/.cache/jaxmps/xla, or $JAXMPS_CACHE_DIR ("off" turns it off), so the second run of a
scene loads its step instead of compiling it (benchmarks/results/startup.md).
"""
from __future__ import annotations

import functools
import os
from pathlib import Path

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
    the simulation passes its `solver.compile.cpu_ynn_fusions`."""
    options = {**compiler_options(ynn_fusions), **kwargs.pop("compiler_options", {})}
    return jax.jit(fn, compiler_options=options or None, **kwargs)


CACHE_ENV = "JAXMPS_CACHE_DIR"


def default_cache_dir():
    """Where compiled programs are kept between runs: $JAXMPS_CACHE_DIR, else
    $XDG_CACHE_HOME/jaxmps/xla (~/.cache/jaxmps/xla); None when $JAXMPS_CACHE_DIR is "off"."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "off", "0", "false", "none") else Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jaxmps" / "xla"


@functools.cache
def use_persistent_cache():
    """Turn on JAX's persistent compilation cache in `default_cache_dir()` (once per process),
    so that a second run of the same scene loads its compiled step instead of compiling it again.
    A cache folder the user configured in JAX itself is left alone. Returns the folder or None."""
    if jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir
    folder = default_cache_dir()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: run without the cache rather than fail
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    # every program, the small ones too: the list allocation's many small eager operations each
    # compile, and they are most of a second run's start-up without the cache (startup.md)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return str(folder)
