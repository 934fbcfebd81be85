"""Probes on known particle arrangements."""
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import probes as pb, scene as sc
from jaxmps.step import State


def state_of(scene, position=None, pressure=None):
    r = jnp.asarray(scene.position if position is None else position, jnp.float32)
    n = r.shape[0]
    p = jnp.zeros(n, jnp.float32) if pressure is None else jnp.asarray(pressure, jnp.float32)
    return State(r, jnp.zeros_like(r), p, jnp.zeros(n, bool), jnp.asarray(0.0), jnp.asarray(0), jnp.zeros(n, bool))


@pytest.mark.parametrize("dimension", [2, 3])
def test_wave_probes_read_zero_on_still_lattice(dimension):
    size = (1.0, 0.4) if dimension == 2 else (0.4, 0.4, 0.3)
    s = sc.tank(size, 0.2, 0.02)
    x = (0.5,) if dimension == 2 else (0.2, 0.2)
    st = state_of(s)
    assert float(pb.wave_highest("a", s, x).reading(st)) == pytest.approx(0.0, abs=1e-6)
    assert float(pb.wave_column("b", s, x).reading(st)) == pytest.approx(0.0, abs=1e-5)
    assert float(pb.wall_max_elevation("c", s).reading(st)) == pytest.approx(0.0, abs=1e-6)


def test_highest_and_column_probes_differ_as_documented():
    l0 = 0.02
    s = sc.tank((1.0, 0.4), 0.2, l0)
    r = s.position.copy()
    # lift one surface particle above the probe by 3 l0 (a droplet): the highest-particle probe
    # reads it, the column probe only gains its volume spread over the Gaussian
    top = np.nonzero((s.kind == sc.FLUID) & (np.abs(r[:, 0] - 0.51) < 1e-9) & (r[:, 1] > 0.18))[0][0]
    r[top, 1] += 3 * l0
    st = state_of(s, r)
    assert float(pb.wave_highest("a", s, (0.51,)).reading(st)) == pytest.approx(3 * l0, abs=1e-6)
    col = float(pb.wave_column("b", s, (0.51,)).reading(st))
    assert col == pytest.approx(0.0, abs=1e-5)  # the particle moved within its own column: same volume


def test_wall_pressure_is_the_mean_over_wall_particles_near_the_point():
    s = sc.tank((1.0, 0.4), 0.2, 0.02)
    p = np.zeros(s.n_particles)
    p[s.kind == sc.WALL] = s.position[s.kind == sc.WALL, 0] * 1000.0  # linear in x
    probe = pb.wall_pressure("p", s, (0.5, -0.01), radius=0.025)  # the two wall particles at x = 0.49, 0.51
    assert float(probe.reading(state_of(s, pressure=p))) == pytest.approx(500.0, rel=1e-5)
    with pytest.raises(ValueError, match="no wall particle"):
        pb.wall_pressure("p", s, (0.5, 0.3))
    with pytest.raises(ValueError, match="horizontal"):
        pb.wave_highest("a", s, (0.5, 0.5))
