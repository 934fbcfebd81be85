"""The pressure system from a real neighbour list: SPD, CG equals a dense solve, and too few
iterations are reported, never returned quietly."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import cases
from jaxmps import operators as ops
from jaxmps import pressure as ppe
from jaxmps.config import Solver
from jaxmps.neighbors import NeighborBuilder
from jaxmps.simulate import CG_FAILED, Simulation
from jaxmps.step import make_model
from jaxmps.surface import free_surface


def system_of(case_name, precision="float32"):
    c = cases.get(case_name)
    s = c.build_scene()
    m = make_model(s, c.fluid, Solver(precision=precision), c.time.dt)
    dtype = m.solver.dtype
    b = NeighborBuilder.for_scene(s, m.solver)
    R = jnp.asarray(s.position, dtype)
    nb = b.allocate(R)
    l0 = s.l0
    pr = ops.pairs(R, nb.idx[: s.n_rows], l0, 2.1 * l0, 4.01 * l0, "improved")
    n = ops.number_density(pr.w_density)
    surface = free_surface(n / m.density_ref.n0, ops.surface_asymmetry(pr, m.density_ref, s.dimension), True,
                           m.solver, m.density_ref.surface_asymmetry)
    return s, ppe.assemble(pr.index, pr.w_laplacian, surface, ops.number_density(pr.w_laplacian),
                           m.laplacian_ref.n0), surface


def test_system_is_symmetric_positive_definite():
    s, sys_, surface = system_of("still-water-2d")
    # the top fluid layer and the walls above the water are surface, nothing in the bulk
    top = s.position[: s.n_fluid, 1] > 0.18
    assert np.asarray(surface)[: s.n_fluid][top].all()
    assert not np.asarray(surface)[: s.n_fluid][~top].any()
    A = np.asarray(ppe.dense_matrix(sys_), float)
    np.testing.assert_allclose(A, A.T, atol=1e-6 * np.abs(A).max())
    assert np.linalg.eigvalsh(A).min() > 0


@pytest.mark.parametrize("precision,tol", [("float32", 1e-5), ("float64", 1e-10)])
def test_cg_matches_dense_solve(precision, tol, rng):
    s, sys_, _ = system_of("still-water-2d", precision)
    dtype = sys_.weight.dtype
    b = jnp.asarray(rng.standard_normal(s.n_rows), dtype)
    x, info = jax.jit(lambda b: ppe.solve(sys_, b, jnp.zeros_like(b), tol, 2000))(b)
    A = np.asarray(ppe.dense_matrix(sys_), float)
    x_dense = np.linalg.solve(A, np.asarray(b, float))
    assert float(info.residual) <= tol
    # error <= cond * residual; measured cond about 1e3 for this system
    err = np.linalg.norm(np.asarray(x, float) - x_dense) / np.linalg.norm(x_dense)
    assert err < 2e3 * tol, err
    assert 0 < int(info.iterations) < 2000


def test_too_few_iterations_are_reported(rng):
    s, sys_, _ = system_of("still-water-2d")
    b = jnp.asarray(rng.standard_normal(s.n_rows), jnp.float32)
    x, info = ppe.solve(sys_, b, jnp.zeros_like(b), 1e-6, 3)
    assert int(info.iterations) == 3
    assert float(info.residual) > 1e-2  # far from converged, and it says so


def test_run_stops_when_cg_does_not_converge():
    c = cases.get("still-water-2d")
    s = c.build_scene()
    m = make_model(s, c.fluid, Solver(cg_maxiter=2), c.time.dt)
    r = Simulation(m, 10).run(n_steps=20)
    assert r.status == CG_FAILED
    assert "pressure solve did not converge" in r.message and "step 1 " in r.message
    assert int(r.state.step) == 0  # the last good state is the initial one
    np.testing.assert_array_equal(np.asarray(r.state.position), s.position.astype(np.float32))


@pytest.mark.parametrize("scale", [1.0, 1e-12])
def test_adjoint_solve_is_right_whatever_the_warm_start(scale, rng):
    """The derivative of x(b) = A^-1 b, warm-started from a large x0, is A^-1 (cotangent) by
    reverse mode and by forward mode, also when the cotangent is tiny against x0: the adjoint
    solve used to start from x0 itself and returned the rest of x0 (a gradient of -2.6e21
    where forward mode gave 0.38, seen while fitting sigma to a drop)."""
    s, sys_, _ = system_of("still-water-2d", "float64")
    A = np.asarray(ppe.dense_matrix(sys_), float)
    b = jnp.asarray(rng.standard_normal(s.n_rows))
    x0 = jnp.asarray(np.linalg.solve(A, np.asarray(b)) * 1.01)  # the warm start of a real run
    c = jnp.asarray(rng.standard_normal(s.n_rows)) * scale
    f = lambda b: jnp.sum(c * ppe.solve(sys_, b, x0, 1e-12, 4000)[0])
    reverse = np.asarray(jax.grad(f)(b))
    expect = np.linalg.solve(A.T, np.asarray(c))
    np.testing.assert_allclose(reverse, expect, rtol=0, atol=1e-8 * np.abs(expect).max())
    forward = float(jax.jvp(f, (b,), (c / scale,))[1])
    assert forward == pytest.approx(float(np.dot(np.asarray(c / scale), expect)) , rel=1e-8)
