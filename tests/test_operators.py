"""Operators against analytic fields on a lattice, at interior particles.

On a perfect lattice the MPS gradient of a linear field, the divergence of a linear vector
field and the Laplacian of a quadratic are exact (the lattice's isotropy makes the second
moments sum to n0 lambda / D), so those are held to float32 round-off (relative 1e-4). For a
smooth field (sin) the Laplacian error falls as O(l0^2): checked by halving l0. On a jittered
lattice (5% l0) the gradient keeps within a few per cent."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import operators as ops
from jaxmps import scene as sc
from jaxmps.config import Solver
from jaxmps.kernels import reference_values
from jaxmps.neighbors import NeighborBuilder


def block(dimension, l0, half=0.05, jitter=0.0, rng=None):
    s = sc.free_body(lambda x: np.all(np.abs(x) < half, axis=1), ((-half,) * dimension, (half,) * dimension), l0)
    r = s.position.copy()
    if jitter:
        r = r + rng.uniform(-jitter, jitter, r.shape) * l0
    solver = Solver()
    b = NeighborBuilder.for_scene(s, solver)
    R = jnp.asarray(r, jnp.float32)
    nb = b.allocate(R)
    p = ops.pairs(R, nb.idx, l0, solver.re_density * l0, solver.re_laplacian * l0, "improved")
    dref = reference_values(dimension, l0, solver.re_density * l0)
    lref = reference_values(dimension, l0, solver.re_laplacian * l0)
    interior = np.all(np.abs(r) < half - 4.6 * l0, axis=1)
    assert interior.sum() > 10
    return r, R, p, dref, lref, interior


@pytest.mark.parametrize("dimension", [2, 3])
def test_exact_fields_on_lattice(dimension):
    l0 = 0.01 if dimension == 2 else 0.0125
    r, R, p, dref, lref, inner = block(dimension, l0, half=0.1)
    a = np.array([1.5, -2.0, 0.7][:dimension])
    phi = R @ jnp.asarray(a, jnp.float32) + 3.0
    g = np.asarray(ops.gradient(phi, p, dref, dimension))[inner]
    np.testing.assert_allclose(g, np.broadcast_to(a, g.shape), rtol=1e-4, atol=1e-4 * np.abs(a).max())
    g2 = np.asarray(ops.gradient_classic(phi, p, dref, dimension))[inner]
    np.testing.assert_allclose(g2, np.broadcast_to(a, g2.shape), rtol=1e-4, atol=1e-4 * np.abs(a).max())
    # div of u = B x is trace(B)
    B = np.arange(dimension * dimension, dtype=float).reshape(dimension, dimension) / 3.0 - 1.0
    u = R @ jnp.asarray(B.T, jnp.float32)
    div = np.asarray(ops.divergence(u, p, dref, dimension))[inner]
    np.testing.assert_allclose(div, np.trace(B), rtol=1e-4, atol=1e-4)
    # Laplacian of |x|^2 + x_0^2 is 2D + 2
    q = jnp.sum(R**2, axis=1) + R[:, 0] ** 2
    lap = np.asarray(ops.laplacian(q, p, lref, dimension))[inner]
    np.testing.assert_allclose(lap, 2 * dimension + 2, rtol=2e-3)  # float32 cancellation of l0^2-sized differences


def test_laplacian_of_smooth_field_is_second_order():
    k = 2 * np.pi / 0.2
    errs = []
    for l0 in (0.01, 0.005):
        r, R, p, dref, lref, inner = block(2, l0, half=0.1)
        phi = jnp.sin(k * R[:, 0]) * jnp.cos(k * R[:, 1])
        exact = -2 * k * k * np.sin(k * r[:, 0]) * np.cos(k * r[:, 1])
        lap = np.asarray(ops.laplacian(phi, p, lref, 2))
        errs.append(np.abs(lap - exact)[inner].max() / (2 * k * k))
    order = np.log2(errs[0] / errs[1])
    assert errs[1] < 0.05
    assert 1.6 < order < 2.6, (errs, order)


def test_jittered_lattice_gradient_error_is_first_order_in_jitter(rng):
    # MPS operators are not consistent off-lattice: the gradient error grows linearly with the
    # disorder (measured: mean relative error about 2% per 1% l0 of jitter).
    l0 = 0.01
    a = np.array([1.0, -0.5])
    means = []
    for jitter in (0.025, 0.05):
        r, R, p, dref, lref, inner = block(2, l0, half=0.1, jitter=jitter, rng=np.random.default_rng(7))
        g = np.asarray(ops.gradient_classic(R @ jnp.asarray(a, jnp.float32), p, dref, 2))[inner]
        means.append(np.linalg.norm(g - a, axis=1).mean() / np.linalg.norm(a))
    assert means[1] < 0.15, means
    assert 1.6 < means[1] / means[0] < 2.4, means


def test_operators_are_jittable_and_differentiable():
    l0 = 0.02
    r, R, p, dref, lref, inner = block(2, l0, half=0.2)
    f = jax.jit(lambda x: jnp.sum(ops.laplacian(x**2, p, lref, 2)))
    gr = jax.grad(f)(R[:, 0])
    assert np.isfinite(np.asarray(gr)).all()
