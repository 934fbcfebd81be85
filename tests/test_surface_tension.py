"""Surface tension: curvature of discs and balls of known radius, the Laplace pressure
of a relaxed drop, the mode-2 oscillation of a 2D drop, and bounded spurious currents.

Float32 throughout. The analytic references are independent of the code: kappa = (D - 1) / R,
p = sigma (D - 1) / R, omega^2 = (n^3 - n) sigma / (rho R^3) for a 2D inviscid drop (n = 2)."""
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import analysis, cases, operators as ops, scene as sc, surface_tension as st
from jaxmps.config import Solver
from jaxmps.neighbors import builder_for
from jaxmps.params import Fluid
from jaxmps.probes import Probe
from jaxmps.simulation import Simulation
from jaxmps.step import make_model
from jaxmps.surface import free_surface

R = 0.1


def mean_surface_curvature(dimension, per_radius):
    """Mean curvature of the free-surface particles (eqs. 10-11) of a lattice ball, over (D-1)/R."""
    l0 = R / per_radius
    s = sc.free_body(lambda x: np.linalg.norm(x, axis=1) < R, (np.full(dimension, -R), np.full(dimension, R)), l0)
    solver = Solver()
    model = make_model(s, Fluid(), solver, 1e-3)
    r = jnp.asarray(s.position, jnp.float32)
    nbrs = builder_for(s, solver).allocate(r)
    p = ops.pairs(r, nbrs.idx[: s.n_fluid], l0, solver.operators.re_density * l0, solver.operators.re_laplacian * l0, solver.operators.kernel)
    lref, dref = model.laplacian_ref, model.density_ref
    ref = st.flat_surface_reference(dimension, l0, solver.operators.re_laplacian * l0, solver.operators.kernel, lref.n0)
    _, kappa = st.acceleration_and_curvature(p, s.n_fluid, dimension, l0, lref.n0, ref, 1.0)
    surface = free_surface(ops.number_density(p.w_density) / dref.n0, ops.surface_asymmetry(p, dref, dimension),
                           True, solver, dref.surface_asymmetry)
    return float(np.mean(np.asarray(kappa)[np.asarray(surface)])) / ((dimension - 1) / R)


@pytest.mark.parametrize("dimension, resolutions", [(2, (10, 20, 40)),
                                                          pytest.param(3, (5, 8, 16), marks=pytest.mark.slow)])
def test_curvature_of_a_ball_converges_to_the_exact_value(dimension, resolutions):
    # measured: 2D 1.142, 1.061, 1.035; 3D 1.350, 1.193, 1.089 (first order in l0 / R: the
    # surface particles sit half a spacing inside R, and the staircase's corners bias the rest)
    errors = [abs(mean_surface_curvature(dimension, k) - 1.0) for k in resolutions]
    assert errors[-1] < 0.10, errors
    assert errors[0] > errors[1] > errors[2], errors
    order = np.polyfit(np.log(resolutions), np.log(errors), 1)[0]
    assert order < -0.7, (errors, order)  # about first order


def test_no_surface_tension_compiles_no_surface_tension_code():
    s = sc.free_body(lambda x: np.linalg.norm(x, axis=1) < R, (np.full(2, -R), np.full(2, R)), R / 5)
    assert make_model(s, Fluid(surface_tension=0.0)).forces == ()
    assert len(make_model(s, Fluid(surface_tension=0.07)).forces) == 1


def laplace(case):
    s = case.build_scene()
    d = s.dimension
    radius = np.sqrt(s.n_fluid * s.l0**2 / np.pi) if d == 2 else (3 * s.n_fluid * s.l0**3 / (4 * np.pi)) ** (1 / 3)
    return (d - 1) * case.fluid.surface_tension / radius, radius


def test_a_square_drop_relaxes_to_the_laplace_pressure():
    c = cases.get("drop-square-2d")
    r = c.run(1.5)
    assert r.ok, r.message
    p_exact, _ = laplace(c)
    late = r.time > 0.9
    # time average (the paper's scheme alternates from step to step by about the Laplace pressure
    # itself here); measured mean 1.023 (the paper's scheme: 0.93-0.95)
    mean = np.mean(r.probes["centre-pressure"][late])
    assert mean == pytest.approx(p_exact, rel=0.10)
    assert np.max(r.diagnostics["max_speed"][late]) < 0.02  # settled: 0.006 m/s measured


def aspect_moment(n_fluid):
    def reading(state):
        x = state.position[:n_fluid] - jnp.mean(state.position[:n_fluid], axis=0)
        return jnp.mean(x[:, 0] ** 2) - jnp.mean(x[:, -1] ** 2)
    return Probe("moment", reading)


@pytest.mark.slow  # 9,600 steps of 1,263 particles: about 90 s on 2 cores (make test-slow)
def test_a_2d_drop_oscillates_at_the_inviscid_frequency():
    # R / l0 = 20: measured 1.012 of the analytic period (1.023 while the centre particle was
    # left out, 1,262 of 1,263; the paper's scheme: 0.935; 0.864 at R / l0 = 10)
    c = cases.get("drop-2d").override({"scene.l0": 0.0005, "time.dt": 1.25e-4})
    scene, model, _ = c.build_parts()
    r = Simulation(model, 100, (aspect_moment(scene.n_fluid),)).run(t_end=0.9)
    assert r.ok, r.message
    _, radius = laplace(c)
    omega = np.sqrt(6 * c.fluid.surface_tension / (c.fluid.density * radius**3))
    period = analysis.zero_crossing_period(r.time, r.probes["moment"])
    assert period == pytest.approx(2 * np.pi / omega, rel=0.10)


def test_a_drop_at_rest_keeps_its_spurious_currents_bounded():
    # a lattice disc is a staircase: it rearranges at first (0.02-0.03 m/s, a third of the
    # capillary speed sqrt(sigma / (rho R)) = 0.085 m/s); what must not happen is growth
    # (measured: 0.015 m/s over the first 0.5 s, 0.019 after 1.5 s; the step is neutral, not damped)
    c = cases.get("drop-2d").override({"scene.deformation": 0.0})
    scene, model, _ = c.build_parts()
    r = Simulation(model, 100).run(t_end=2.0)  # about 6.6 periods of mode 2
    assert r.ok, r.message
    speed, t = r.diagnostics["max_speed"], r.time
    first, last = speed[t < 0.5].max(), speed[t > 1.5].max()
    assert last < 0.05 and last <= 1.5 * first, (first, last)
