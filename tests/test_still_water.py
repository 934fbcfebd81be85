"""Still water: the tank at rest stays at rest and holds hydrostatic pressure.

References: hydrostatics, p = rho g (h - z), and the wave speed sqrt(g h) as the speed scale.
The default (stable) scheme from the case's settled start (1 s of damped relaxation), float32,
dt = 2e-3 s, l0 = 0.02 m, 5 s; tolerances and what was measured:
- time-averaged pressure of the bottom wall particles at the centre within 2% of the hydrostatic
  pressure at their height, rho g (h - z_wall) with z_wall = -l0/2 (the wall layer sits half a
  spacing below the wall surface; measured +0.33%), and its mean step-to-step change under 3%
  of that (measured 1.3e-4%; the paper's scheme alternates by about 25%);
- particle velocities averaged over the last second below 0.3% of sqrt(g h) (spurious flow;
  measured 0.085%), the largest speed over the last 2 s below 1% (measured 0.20%). The paper's
  scheme (`solver.method.scheme = "paper"`) fails both: a particle-scale jitter of 4-10% that regrows
  after any settling (benchmarks/results/still_water.md); the stable scheme unsettled, from the
  lattice, keeps 7.1% (why the case settles);
- the surface (highest particle in each 2 l0 wide column) within 0.5 l0 of its median
  (measured 0.13 l0);
- no fluid particle leaves the tank.
"""
import numpy as np
import pytest

from jaxmps import cases
from jaxmps.simulation import Simulation

G = 9.81


def run_still(name, t_end, average_over, chunk, overrides=None):
    c = cases.get(name) if overrides is None else cases.get(name).override(overrides)
    setup = c.build()  # the case's settled start
    s, m, state = setup.scene, setup.model, setup.start
    sim = Simulation(setup, chunk)
    velocities = []

    def keep(chunk):
        if chunk.time[-1] > t_end - average_over - 1e-9:
            velocities.append(np.asarray(chunk.state.velocity[: s.n_fluid]))

    r = sim.run(t_end=t_end, state=state, on_chunk=keep)
    return c, s, r, np.stack(velocities)


@pytest.fixture(scope="module")
def still_2d():
    return run_still("still-water-2d", 5.0, 1.0, 25)


def check(c, s, r, velocities, t_avg, p_tol, mean_speed_tol, max_speed_tol):
    h = s.still_level  # the case's depth, or the close packing's level as packed on planes
    assert r.ok, r.message
    pos = np.asarray(r.state.position[: s.n_fluid])
    size = np.asarray(c.scene.tank)
    assert (pos[:, :-1] > 0).all() and (pos[:, :-1] < size[:-1]).all() and (pos[:, -1] < size[-1]).all()
    late = r.time > r.time[-1] - t_avg
    p_hydrostatic = 1000 * G * (h + 0.5 * s.l0)
    p_bottom = r.probes["bottom-centre"][late]
    assert abs(p_bottom.mean() / p_hydrostatic - 1) < p_tol, p_bottom.mean()
    assert np.mean(np.abs(np.diff(p_bottom))) < 0.03 * p_hydrostatic  # no step-to-step alternation
    c_wave = np.sqrt(G * h)
    mean_flow = np.linalg.norm(velocities.mean(axis=0), axis=1).max()
    assert mean_flow < mean_speed_tol * c_wave, mean_flow
    assert r.diagnostics["max_speed"][late].max() < max_speed_tol * c_wave
    return pos


def test_still_water_2d(still_2d):
    c, s, r, vel = still_2d
    pos = check(c, s, r, vel, 2.0, 0.02, 0.003, 0.01)
    l0 = s.l0
    edges = np.arange(0.0, c.scene.tank[0] + 1e-9, 2 * l0)
    tops = np.array([pos[(pos[:, 0] >= a) & (pos[:, 0] < b), 1].max() for a, b in zip(edges[:-1], edges[1:])])
    assert np.abs(tops - np.median(tops)).max() < 0.5 * l0
    # the surface sits where the particles put it: the top layer's centres half a spacing below h
    assert abs(np.median(tops) - (c.scene.depth - 0.5 * l0)) < 0.5 * l0
    # wave probes read still water: the highest-particle probe within one layer (it reads the top
    # particle of the surface row: measured 0.21 l0; 0.1-0.54 l0 in the paper's disordered surface
    # layer), the smooth column-height probe within 0.25 l0 (measured 0.015 l0)
    late = r.time > r.time[-1] - 2.0
    assert abs(r.probes["centre"][late].mean()) < l0
    assert abs(r.probes["centre-column"][late].mean()) < 0.25 * l0


def test_still_water_3d():
    # 0.2 m x 0.2 m base, 0.1 m deep (five layers), l0 = 0.02 m, settled 1 s, then 1 s, on its
    # default walls, planes (walls.py). Hydrostatic: bottom pressure within 2% of rho g (h + l0/2)
    # (measured +0.30%; -2.6% on wall particles). Not yet still: the cubic lattice's slow modes stay
    # (docs/method-choices.md, "Walls as planes"): largest speed 8.5% of sqrt(g h) over the last
    # 0.5 s (9.7% on wall particles), against a target of 1%. Bounds are set above the measurement
    # so that a regression shows.
    c, s, r, vel = run_still("still-water-3d", 1.0, 0.5, 25)
    assert s.walls == "planes"
    check(c, s, r, vel, 0.5, 0.02, 0.05, 0.15)


@pytest.mark.slow  # the fcc packing is one setting away, not a default (about 50 s)
def test_still_water_3d_on_the_fcc_packing_and_planes_is_still():
    # The fcc packing on planes (walls.py tabulates the close packings; the fluid fills the tank,
    # scene.tank) meets the still-water bounds that the cubic lattice does not: over the last 0.5 s
    # of 1 s after the settling, largest speed under 1% of sqrt(g h), mean flow under 0.3%, bottom
    # pressure within 2% of rho g (h + l0/2), h the level as packed (benchmarks/results/still_water_3d.md,
    # 5 s: 0.87%, 0.05%, -0.79%). Its linearised step still has slow modes at the walls (1.0196 per
    # step) and its waves run fast (docs/method-choices.md, "Walls as planes"): not the 3D default.
    c, s, r, vel = run_still("still-water-3d", 1.0, 0.5, 25,
                             {"solver.method.packing": "fcc", "scene.walls": "planes"})
    assert s.walls == "planes" and s.packing == "fcc"
    check(c, s, r, vel, 0.5, 0.02, 0.003, 0.01)
