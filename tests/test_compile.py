"""jaxmps.compile.jit: jax.jit plus the CPU compile options (docs/method-choices.md, "Compiling for
the CPU"). The speed it buys is measured in benchmarks/step_profile.py, not here."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import compile as jc

YNN = '"kind":"__ynn_fusion"'  # how compiled HLO marks a YNNPACK fusion


def pair_distances(position, index):
    # the shape that made XLA's YNNPACK fusions slow: a sum over the D components of (N, K, D)
    offset = position.at[index].get(mode="promise_in_bounds") - position[: index.shape[0], None, :]
    return jnp.sum(offset**2, axis=-1)


def test_jit_compiles_without_ynn_fusions_and_computes_the_same():
    rng = np.random.default_rng(0)
    position = jnp.asarray(rng.random((5000, 2)), jnp.float32)
    index = jnp.asarray(rng.integers(0, 5000, (4500, 85)), jnp.int32)
    ours = jc.jit(pair_distances)
    text = ours.lower(position, index).compile().as_text()
    assert YNN not in text
    np.testing.assert_allclose(ours(position, index), jax.jit(pair_distances)(position, index), rtol=1e-6)
    # that XLA's default does make them is asserted by test_a_simulation_compiles_as_its_solver_says
    if jax.default_backend() == "cpu":
        assert jc.compiler_options() == jc.CPU_OPTIONS


def test_jit_passes_arguments_through():
    # static arguments and a caller's own compiler options reach jax.jit
    f = jc.jit(lambda x, n: x * n, static_argnums=1, compiler_options={"xla_embed_ir_in_executable": False})
    assert float(f(jnp.float32(2.0), 3)) == 6.0


def test_the_setting_is_a_boolean():
    from jaxmps.config import Solver
    with pytest.raises(ValueError, match=r"solver.compile.cpu_ynn_fusions: 'on' must be True or False"):
        Solver().replace(cpu_ynn_fusions="on")


def test_a_simulation_compiles_as_its_solver_says():
    from jaxmps import scene as sc
    from jaxmps.config import Solver
    from jaxmps.simulation import Simulation
    from jaxmps.step import make_model
    s = sc.tank((0.2, 0.2), 0.1, 0.02)
    for keep in (False, True):
        sim = Simulation(make_model(s, solver=Solver().replace(cpu_ynn_fusions=keep)), 2)
        state = sim.init_fn()
        nbrs = sim.model.neighbors.allocate(state.position)
        args = (state, nbrs, sim.params(), jnp.int32(2))
        text = sim.chunk.lower(*args).compile().as_text()
        assert (YNN in text) == keep


def test_a_second_run_loads_its_compiled_chunk_from_the_persistent_cache(tmp_path):
    """`jaxmps run` twice with one cache folder: the first run writes compiled programs there,
    the second finds them (JAX counts persistent-cache hits) and gets to its first chunk
    sooner. The cache is off for the rest of the suite (conftest.py)."""
    import os
    import re
    import subprocess
    import sys
    cache = tmp_path / "cache"
    env = dict(os.environ, JAXMPS_CACHE_DIR=str(cache))
    args = [sys.executable, "-m", "jaxmps", "run", "dam-break-2d", "--set", "scene.l0=0.05", "--set", "time.dt=2e-3",
            "--set", "time.t_end=0.1", "--set", "time.chunk_steps=25", "--quiet", "--no-plots"]
    first = [], []
    for k in range(2):
        r = subprocess.run([*args, "-o", f"run{k}"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert not list((tmp_path / f"run{k}").glob("*.png"))  # --no-plots
        first[k].append(float(re.search(r"first chunk of 25 done ([0-9.]+) s after start", r.stdout).group(1)))
        if k == 0:
            entries = sorted(p.name for p in cache.iterdir())
            assert any("chunk" in name for name in entries), entries  # the run's scan was written
    assert first[1][0] < first[0][0]


def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(jc.CACHE_ENV, "off")
    assert jc.default_cache_dir() is None
    monkeypatch.setenv(jc.CACHE_ENV, str(tmp_path / "x"))
    assert jc.default_cache_dir() == tmp_path / "x"
    monkeypatch.delenv(jc.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert jc.default_cache_dir() == tmp_path / "jaxmps" / "xla"
