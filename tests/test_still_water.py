"""Still water: the tank at rest stays at rest and holds hydrostatic pressure.

References: hydrostatics, p = rho g (h - z), and the wave speed sqrt(g h) as the speed scale.
Tolerances (float32, dt = 2e-3 s, l0 = 0.02 m) and what was measured:
- time-averaged pressure of the bottom wall particles at the centre within 5% of the hydrostatic
  pressure at their height, rho g (h - z_wall) with z_wall = -l0/2 (the wall layer sits half a
  spacing below the wall surface; measured +1.8 to +2.4% in 2D, which is +6.8 to +7.5% against
  rho g h);
- particle velocities averaged over the last second below 1.5% of sqrt(g h) (spurious flow);
  the instantaneous maximum below 12%. The runs are chaotic at the particle scale, so changes
  at round-off level move these figures: measured mean flow 0.73% / 1.19% / 1.11% / 0.88% /
  1.07% and maximum 4.2% / 4.6% / 6.4% / 9.9% / 5.6% (rows in jax-md order; ordered for the
  density slots; float64; cg_tol 1e-6; dt 1.9 ms), 1.9-2.5% maximum with the uncorrected
  operators, whose lattice stiffness also held particle-scale disorder down
  (docs/method-choices.md, "The corrective matrix"). The target is a maximum below 1%: not
  met (a particle-scale jitter that regrows within 0.5 s after a damped settling, at dt 2 ms
  and 1 ms alike);
- the surface (highest particle in each 2 l0 wide column) within 0.5 l0 of its median
  (measured 0.33-0.42 l0);
- no fluid particle leaves the tank.
"""
import numpy as np
import pytest

from jaxmps import cases
from jaxmps.simulate import Simulation
from jaxmps.step import make_model

G = 9.81


def run_still(name, t_end, average_over, chunk):
    c = cases.get(name)
    s = c.build_scene()
    m = make_model(s, c.fluid, c.solver, c.time.dt)
    sim = Simulation(m, chunk, c.build_probes(s))
    velocities = []

    def keep(chunk):
        if chunk.time[-1] > t_end - average_over - 1e-9:
            velocities.append(np.asarray(chunk.state.velocity[: s.n_fluid]))

    r = sim.run(t_end=t_end, on_chunk=keep)
    return c, s, r, np.stack(velocities)


@pytest.fixture(scope="module")
def still_2d():
    return run_still("still-water-2d", 5.0, 1.0, 25)


def check(c, s, r, velocities, t_avg, p_tol, mean_speed_tol, max_speed_tol):
    h = c.scene.depth
    assert r.ok, r.message
    pos = np.asarray(r.state.position[: s.n_fluid])
    size = np.asarray(c.scene.tank)
    assert (pos[:, :-1] > 0).all() and (pos[:, :-1] < size[:-1]).all() and (pos[:, -1] < size[-1]).all()
    late = r.time > r.time[-1] - t_avg
    p_bottom = r.probes["bottom-centre"][late].mean()
    assert abs(p_bottom / (1000 * G * (h + 0.5 * s.l0)) - 1) < p_tol, p_bottom
    c_wave = np.sqrt(G * h)
    mean_flow = np.linalg.norm(velocities.mean(axis=0), axis=1).max()
    assert mean_flow < mean_speed_tol * c_wave, mean_flow
    assert r.diagnostics["max_speed"][late].max() < max_speed_tol * c_wave
    return pos


def test_still_water_2d(still_2d):
    c, s, r, vel = still_2d
    pos = check(c, s, r, vel, 2.0, 0.05, 0.015, 0.12)
    l0 = s.l0
    edges = np.arange(0.0, c.scene.tank[0] + 1e-9, 2 * l0)
    tops = np.array([pos[(pos[:, 0] >= a) & (pos[:, 0] < b), 1].max() for a, b in zip(edges[:-1], edges[1:])])
    assert np.abs(tops - np.median(tops)).max() < 0.5 * l0
    # the surface sits where the particles put it: the top layer's centres half a spacing below h
    assert abs(np.median(tops) - (c.scene.depth - 0.5 * l0)) < 0.5 * l0
    # wave probes read still water: the highest-particle probe within one layer (it reads the top
    # particle of a disordered surface layer, measured 0.1-0.54 l0), the smooth column-height
    # probe within 0.25 l0 (measured 0.08 l0)
    late = r.time > r.time[-1] - 2.0
    assert abs(r.probes["centre"][late].mean()) < l0
    assert abs(r.probes["centre-column"][late].mean()) < 0.25 * l0


def test_still_water_3d():
    # 0.2 m x 0.2 m base, 0.1 m deep (five layers), l0 = 0.02 m, 1 s. Stable and hydrostatic
    # (bottom pressure measured -2.8% against rho g (h + l0/2)), but not yet still: the bottom
    # layer of a cubic lattice rearranges and keeps a spurious motion of about 0.1-0.26 m/s
    # (10-26% of sqrt(g h)) at this coarse resolution, mean flow 4.7%. Bounds are set just above
    # the measurement so that a regression shows; the 2D bounds are the target.
    c, s, r, vel = run_still("still-water-3d", 1.0, 0.5, 25)
    check(c, s, r, vel, 0.5, 0.05, 0.08, 0.35)
