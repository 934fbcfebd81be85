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

from jaxmps import operators as ops, scene as sc
from jaxmps.config import Solver
from jaxmps.kernels import reference_values
from jaxmps.neighbors import builder_for


def block(dimension, l0, half=0.05, jitter=0.0, rng=None):
    s = sc.free_body(lambda x: np.all(np.abs(x) < half, axis=1), ((-half,) * dimension, (half,) * dimension), l0)
    r = s.position.copy()
    if jitter:
        r = r + rng.uniform(-jitter, jitter, r.shape) * l0
    solver = Solver()
    b = builder_for(s, solver)
    R = jnp.asarray(r, jnp.float32)
    nb = b.allocate(R)
    p = ops.pairs(R, nb.idx, l0, solver.operators.re_density * l0, solver.operators.re_laplacian * l0, "improved")
    dref = reference_values(dimension, l0, solver.operators.re_density * l0)
    lref = reference_values(dimension, l0, solver.operators.re_laplacian * l0)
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


def _strained(dimension, l0, strain):
    """A block of lattice particles under the homogeneous deformation x -> (I + E) x."""
    s = sc.free_body(lambda x: np.all(np.abs(x) < 0.1, axis=1), ((-0.1,) * dimension, (0.1,) * dimension), l0)
    e = np.zeros((dimension, dimension))
    e[0, -1] = e[-1, 0] = strain  # a shear, as a standing wave's potential flow makes
    e[0, 0], e[-1, -1] = strain / 2, -strain / 2
    r = s.position @ (np.eye(dimension) + e).T
    solver = Solver()
    R = jnp.asarray(r, jnp.float32)
    nb = builder_for(s, solver).allocate(R)
    p = ops.pairs(R, nb.idx, l0, solver.operators.re_density * l0, solver.operators.re_laplacian * l0, "improved")
    dref = reference_values(dimension, l0, solver.operators.re_density * l0)
    a = ops.corrective_inverse(ops.correction_matrix(p, dref, dimension), solver.operators.correction_det_low,
                               solver.operators.correction_det_high)
    # rows whose neighbours' neighbourhoods are complete too (2 x 2.1 l0 from the block's edge)
    inner = np.all(np.abs(s.position) < 0.1 - 4.5 * l0, axis=1)
    return R, p, dref, a, inner


@pytest.mark.parametrize("dimension", [2, 3])
def test_closed_form_determinant_and_inverse(dimension, rng):
    # the corrective inverse's closed form against LAPACK (float64 on the host): near-identity
    # matrices as M_i is, and a general one; float32 round-off, relative 1e-5
    m = np.eye(dimension) + 0.3 * rng.standard_normal((50, dimension, dimension))
    det, adjugate = ops.determinant_and_adjugate(jnp.asarray(m, jnp.float32))
    np.testing.assert_allclose(det, np.linalg.det(m), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(adjugate) / np.asarray(det)[:, None, None], np.linalg.inv(m),
                               rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="only 2 and 3"):
        ops.determinant_and_adjugate(jnp.eye(4)[None])


@pytest.mark.parametrize("dimension", [2, 3])
def test_corrective_matrix_makes_operators_exact_on_a_strained_lattice(dimension):
    # eqs. 5-6 are exact on the regular lattice only: under a 5% shear the plain gradient of a
    # linear field is off by about 0.4 x the strain (measured 2-3%), the error that made waves
    # too fast (docs/method-choices.md). With the corrective matrix both are exact to float32
    # round-off at interior particles (1e-3 of |grad phi|: the field's offset 3 against
    # differences of 0.03 a spacing costs two digits; measured 2e-4), where the repulsion sum r_ij W / r^2 vanishes and
    # the neighbours' matrices A_j equal the row's own.
    R, p, dref, a, inner = _strained(dimension, 0.01 if dimension == 2 else 0.0125, 0.05)
    grad = np.array([1.5, -2.0, 0.7][:dimension])
    phi = R @ jnp.asarray(grad, jnp.float32) + 3.0
    plain = np.asarray(ops.gradient(phi, p, dref, dimension))[inner]
    corrected = np.asarray(ops.gradient(phi, p, dref, dimension, a))[inner]
    scale = np.linalg.norm(grad)
    assert np.linalg.norm(plain - grad, axis=1).max() / scale > 1e-2
    np.testing.assert_allclose(corrected, np.broadcast_to(grad, corrected.shape), atol=1e-3 * scale)
    B = np.arange(dimension * dimension, dtype=float).reshape(dimension, dimension) / 3.0 - 1.0
    u = R @ jnp.asarray(B.T, jnp.float32)
    plain = np.asarray(ops.divergence(u, p, dref, dimension))[inner]
    corrected = np.asarray(ops.divergence(u, p, dref, dimension, a))[inner]
    # plain: 0.4% (2D) of |B| for this B; corrected: round-off
    assert np.abs(plain - np.trace(B)).max() > 2e-3 * np.abs(B).max()
    np.testing.assert_allclose(corrected, np.trace(B), atol=2e-4 * np.abs(B).max())


def test_corrected_gradient_is_the_divergence_adjoint(rng):
    # sum_i p_i div_i(u) = -sum_i u_i . grad_i(p) for any fields: the pair eq. 5 / eq. 6 has
    # this, and the corrected pair keeps it (the projection's energy balance rests on it). The
    # block's boundary rows (det M < 0.7) mix corrected and plain rows, so it is checked there too.
    R, p, dref, a, inner = _strained(2, 0.01, 0.03)
    phi = jnp.asarray(rng.standard_normal(R.shape[0]), jnp.float32)
    u = jnp.asarray(rng.standard_normal(R.shape), jnp.float32)
    terms = phi * ops.divergence(u, p, dref, 2, a)
    lhs = float(jnp.sum(terms))
    rhs = -float(jnp.sum(u * ops.gradient(phi, p, dref, 2, a)))
    scale = float(jnp.sum(jnp.abs(terms)))  # float32 sums of about 1,600 terms of either sign
    assert abs(lhs - rhs) < 1e-5 * scale, (lhs, rhs, scale)
    assert abs(lhs) > 1e-3 * scale, (lhs, scale)  # not trivially zero (random fields: about N^-1/2)


def test_a_particle_out_of_reach_is_in_no_pair_and_the_others_keep_theirs():
    """`out_of_reach` takes inactive particles out of every pair by position alone: their own
    rows, the slots that point at them (two neighbouring inactive ones included) get zero
    weight at both radii, and every pair between active particles keeps its weight exactly."""
    l0 = 0.01
    solver = Solver()
    s = sc.free_body(lambda x: np.all(np.abs(x) < 0.05, axis=1), ((-0.05,) * 2, (0.05,) * 2), l0)
    R = jnp.asarray(s.position, jnp.float32)
    nb = builder_for(s, solver).allocate(R)
    centre = int(np.argmin(np.sum(s.position**2, axis=1)))
    beside = int(np.argsort(np.sum((s.position - s.position[centre]) ** 2, axis=1))[1])
    active = np.ones(len(R), bool)
    active[[centre, beside]] = False
    reach = 0.1 + solver.operators.re_laplacian * l0  # the block's extent plus the larger radius
    args = (l0, solver.operators.re_density * l0, solver.operators.re_laplacian * l0, "improved")
    p = ops.pairs(ops.out_of_reach(R, jnp.asarray(active), reach), nb.idx, *args)
    q = ops.pairs(R, nb.idx, *args)
    idx = np.asarray(nb.idx)
    touches = ~active[:, None] | ~active[np.minimum(idx, len(R) - 1)]
    for w, w_all in ((p.w_density, q.w_density), (p.w_laplacian, q.w_laplacian)):
        w, w_all = np.asarray(w), np.asarray(w_all)
        assert np.all(w[touches] == 0.0)
        assert np.array_equal(w[~touches], w_all[~touches])
        assert np.sum(w_all[touches] > 0) > 40  # the two had pairs, among them each other
    assert np.asarray(q.w_density)[centre][idx[centre] == beside] > 0
