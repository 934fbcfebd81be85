"""MPS particle operators (eqs. 4-7, 9) over a Dense (N x K) neighbour layout.

`pairs` computes what every operator needs once per step: the neighbour index (padding
mapped onto the particle itself, with zero weight), r_j - r_i, |r_ij|^2, the kernel
weights at both radii and W / r^2 at the density radius. Every operator is then a gather and a row sum.

Rows are a prefix of the particles: a `Pairs` built from the first M rows of the neighbour
index evaluates operators at particles 0..M-1 only, gathering neighbour values from the
full-length field (the scenes order particles fluid, wall, ghost for this).
"""
from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from .kernels import ReferenceValues, weight


class Pairs(NamedTuple):
    index: jnp.ndarray  # (N, K) neighbour j of row i; padding points at i itself
    offset: jnp.ndarray  # (N, K, D) r_j - r_i
    distance2: jnp.ndarray  # (N, K) |r_ij|^2, clamped away from 0 (padding and coincident pairs)
    distance: jnp.ndarray  # (N, K) |r_ij|, the root of distance2
    w_density: jnp.ndarray  # (N, K) W(r_ij) at re_density, 0 for padding
    w_laplacian: jnp.ndarray  # (N, K) W(r_ij) at re_laplacian, 0 for padding
    # (N, K) W(r_ij) / |r_ij|^2 at re_density: the pair factor of eqs. 5-6 and the corrective
    # matrix, formed once here rather than by each of them (the divergence's rows and the
    # gradient's fluid rows are slices of one array)
    w_density_r2: jnp.ndarray


def gather(values, index):
    """values[index] for neighbour indices, which are always in bounds (padding points at the row
    itself): promising that skips the negative-index wrap and bounds handling of plain indexing
    [choice: faster, docs/method-choices.md]."""
    return values.at[index].get(mode="promise_in_bounds")


def pairs(position, neighbor_index, l0, re_density, re_laplacian, kernel) -> Pairs:
    """Pair geometry from positions and a Dense jax-md index (padded with N). A particle that
    must take part in no pair (an escaped one) is placed out of reach first (`out_of_reach`)."""
    rows = neighbor_index.shape[0]
    valid = listed(neighbor_index, position.shape[0])
    j = jnp.where(valid, neighbor_index, jnp.arange(rows)[:, None])
    offset = gather(position, j) - position[:rows, None, :]
    # clamp before the root: sqrt(0) has an infinite derivative, and a NaN gradient would follow.
    d2 = jnp.maximum(jnp.sum(offset**2, axis=-1), (1e-6 * l0) ** 2)
    r = jnp.sqrt(d2)
    w_d = jnp.where(valid, weight(r, re_density, kernel, jnp), 0.0)
    w_l = jnp.where(valid, weight(r, re_laplacian, kernel, jnp), 0.0)
    return Pairs(j, offset, d2, r, w_d, w_l, w_d / d2)


def listed(neighbor_index, n: int):
    """Which slots of a Dense index (padded with n) hold a pair."""
    return neighbor_index < n


def out_of_reach(position, active, reach: float):
    """The positions with every inactive particle moved out of reach: particle i by
    (i + 1) * 2 * `reach` along the first axis, so that its distance to any other particle,
    moved or not, is at least `reach` (the caller's domain extent plus the largest kernel
    radius, `step.Model.escape_reach`), and every kernel weight of its pairs is zero. The pair
    geometry then needs no per-pair mask of the flag [choice: docs/method-choices.md, "Half the 2D
    step: what was found"]."""
    shift = (jnp.arange(position.shape[0], dtype=position.dtype) + 1.0) * (2.0 * reach)
    return position.at[:, 0].add(jnp.where(active, 0.0, shift))


def apply_matrix(a, v):
    """a @ v over stacks of D x D matrices and D-vectors (broadcast leading axes), as a product
    and a sum: XLA's CPU runs einsum's batched dot of 2 x 2 or 3 x 3 blocks as a slow generic
    dot, where the elementwise form fuses into the loop that reads the pairs."""
    return jnp.sum(a * v[..., None, :], axis=-1)


def _rows(phi, p: Pairs):
    return phi[: p.index.shape[0]]


def rows(p: Pairs, m: int) -> Pairs:
    """The first m rows of `p` (for example the fluid particles only)."""
    return Pairs(*(a[:m] for a in p))


def columns(p: Pairs, k: int) -> Pairs:
    """The first k pair slots of every row: with the ordered rows of `neighbors.Neighbors`
    (k = its `density_slots`), every pair within the density radius, so the operators at that
    radius need not read the rest."""
    return Pairs(*(a[:, :k] for a in p))


def number_density(w):
    """eq. 4: n_i = sum_j W(r_ij)."""
    return jnp.sum(w, axis=1)


def gradient(phi, p: Pairs, ref: ReferenceValues, dimension: int, correction=None):
    """eq. 5, the paper's symmetric form: D/n0 sum (phi_j + phi_i) r_ij / |r_ij|^2 W.

    With `correction` (A, (N, D, D) over all particles, `corrective_inverse`): the gradient
    adjoint to the corrected divergence, D/n0 sum (phi_i A_i + phi_j A_j) r_ij / |r_ij|^2 W,
    which is eq. 5 where A = I. Exact for a linear field wherever A = M^-1, apart from the
    repulsion 2 phi_i A_i sum r_ij W / r^2 that keeps eq. 5 stable (zero on a regular lattice)."""
    f = p.w_density_r2
    if correction is None:
        s = (gather(phi, p.index) + _rows(phi, p)[:, None]) * f
        return dimension / ref.n0 * jnp.sum(s[..., None] * p.offset, axis=1)
    rows = p.index.shape[0]
    mapped = apply_matrix(gather(correction, p.index), p.offset)  # A_j r_ij
    neighbours = jnp.sum((gather(phi, p.index) * f)[..., None] * mapped, axis=1)
    own = apply_matrix(correction[:rows], jnp.sum(f[..., None] * p.offset, axis=1))
    return dimension / ref.n0 * (neighbours + _rows(phi, p)[:, None] * own)


def correction_matrix(p: Pairs, ref: ReferenceValues, dimension: int):
    """M_i = D/n0 sum r_ij r_ij^T / |r_ij|^2 W (the gradient radius): the identity on a regular
    lattice with a full neighbourhood, off it by O(strain) wherever the particles are deformed,
    which eqs. 5-6 turn into an O(1) error in a wave's restoring force [choice:
    docs/method-choices.md, "The corrective matrix"]."""
    f = p.w_density_r2
    outer = p.offset[..., :, None] * p.offset[..., None, :]
    return dimension / ref.n0 * jnp.sum(f[..., None, None] * outer, axis=1)


def corrective_inverse(m, det_low: float, det_high: float):
    """A_i = M_i^-1 where det M_i >= det_high, blended into the identity at det_low and below: a
    free-surface or splash neighbourhood, where M_i is near singular and its inverse would
    amplify noise, keeps the plain operators (Khayyer & Gotoh 2011 correct everywhere). The blend
    is a smoothstep, so a run stays differentiable as a particle's det M crosses the band."""
    eye = jnp.eye(m.shape[-1], dtype=m.dtype)
    det, _ = determinant_and_adjugate(m)
    safe = jnp.where((det > det_low)[:, None, None], m, eye)
    x = jnp.clip((det - det_low) / (det_high - det_low), 0.0, 1.0)
    s = (x * x * (3.0 - 2.0 * x))[:, None, None]
    safe_det, adjugate = determinant_and_adjugate(safe)
    return s * adjugate / safe_det[:, None, None] + (1.0 - s) * eye


def determinant_and_adjugate(m):
    """det M and adj M (M^-1 = adj M / det M) of a stack of 2 x 2 or 3 x 3 matrices, in closed
    form: elementwise arithmetic, where jnp.linalg's batched LU runs one tiny factorisation per
    particle, slowly on the CPU (docs/method-choices.md, "Compiling for the CPU")."""
    if m.shape[-1] == 2:
        a, b, c, d = m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1]
        adjugate = jnp.stack([jnp.stack([d, -b], axis=-1), jnp.stack([-c, a], axis=-1)], axis=-2)
        return a * d - b * c, adjugate
    if m.shape[-1] == 3:
        # the rows of adj M are the cross products of M's columns, c1 x c2, c2 x c0, c0 x c1
        c0, c1, c2 = m[..., :, 0], m[..., :, 1], m[..., :, 2]
        rows = [jnp.cross(c1, c2), jnp.cross(c2, c0), jnp.cross(c0, c1)]
        return jnp.sum(c0 * rows[0], axis=-1), jnp.stack(rows, axis=-2)
    raise ValueError(f"determinant_and_adjugate: {m.shape[-1]} x {m.shape[-1]} matrices; only 2 and 3")


def gradient_classic(phi, p: Pairs, ref: ReferenceValues, dimension: int):
    """Classic MPS form: D/n0 sum (phi_j - phi_min,i) r_ij / |r_ij|^2 W, phi_min over the
    neighbours within re (and i itself)."""
    pj = gather(phi, p.index)
    inside = p.w_density > 0
    phi_min = jnp.minimum(_rows(phi, p), jnp.min(jnp.where(inside, pj, jnp.inf), axis=1))
    s = (pj - phi_min[:, None]) * p.w_density_r2
    return dimension / ref.n0 * jnp.sum(s[..., None] * p.offset, axis=1)


def divergence(u, p: Pairs, ref: ReferenceValues, dimension: int, correction=None):
    """eq. 6: D/n0 sum (u_j - u_i) . r_ij / |r_ij|^2 W; with `correction` (A, see `gradient`)
    each row's pair vectors are mapped by A_i, exact for a linear field wherever A_i = M_i^-1."""
    du = gather(u, p.index) - _rows(u, p)[:, None, :]
    e = p.offset if correction is None else apply_matrix(correction[: p.index.shape[0], None], p.offset)
    s = jnp.sum(du * e, axis=-1) * p.w_density_r2
    return dimension / ref.n0 * jnp.sum(s, axis=1)


def laplacian(phi, p: Pairs, ref: ReferenceValues, dimension: int):
    """eq. 7: 2D/(n0 lambda) sum (phi_j - phi_i) W, for scalar (N,) or vector (N, D) phi."""
    d = gather(phi, p.index) - _rows(phi, p)[:, None]
    w = p.w_laplacian if phi.ndim == 1 else p.w_laplacian[..., None]
    return 2.0 * dimension / (ref.n0 * ref.lam) * jnp.sum(d * w, axis=1)


def surface_asymmetry(p: Pairs, ref: ReferenceValues, dimension: int, beyond=None):
    """eq. 11: |F_i| with F_i = D/n0 sum (r_i - r_j) / |r_ij| W; `beyond` (N, D): the raw sum
    sum (r_j - r_i) W / |r_ij| of neighbours the pairs do not hold (walls as planes)."""
    s = jnp.sum(p.offset * (p.w_density / p.distance)[..., None], axis=1)
    if beyond is not None:
        s = s + beyond
    f = -dimension / ref.n0 * s
    return jnp.sqrt(jnp.maximum(jnp.sum(f**2, axis=-1), 0.0) + 1e-30)
