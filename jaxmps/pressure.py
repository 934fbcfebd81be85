"""The pressure Poisson equation (eq. 8) with the improved Dirichlet condition (eqs. 12-14),
solved matrix-free by preconditioned conjugate gradient.

Two preconditioners: Jacobi, and a two-level one (Jacobi plus a coarse-grid correction on
aggregates: the unknowns inside one cell of a regular grid over the domain). Jacobi's CG needs
iterations in proportion to the system's width in particles, which makes a step's cost per
particle grow with N; the coarse correction removes the smooth error CG is slow on. Its coarse
matrix is block tridiagonal over slabs of the grid, factored block by block (`coarse_factor`)
at each neighbour-list rebuild and kept in between (`CoarseSpace`), so its cost grows with the
number of cells, not their square; it is applied by deflation (the default) or added to Jacobi
[choice: benchmarks/results/solver_speed.md, docs/method-choices.md].

With the sign flipped the MPS Laplacian is symmetric; the virtual atmospheric particles of a
surface row add to its diagonal only, which makes every connected cluster holding a surface
particle strictly diagonally dominant somewhere, hence the system SPD. Only fluid and wall particles are unknowns (ghost pressures are filled in
afterwards), so the operator is SPD on the whole space it acts on, which the implicit (adjoint)
differentiation of `lax.custom_linear_solve` needs (its transpose solve reuses the same CG).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.scipy.linalg import solve_triangular

from .coarse_grid import CoarseGrid
from .operators import gather


class PressureSystem(NamedTuple):
    """A p = b in ELL layout: (A p)_i = sum_k weight_ik (p_i - p_index_ik) + virtual_i p_i."""

    index: jnp.ndarray  # (M, K)
    weight: jnp.ndarray  # (M, K) off-diagonal couplings (positive), zero where not coupled
    virtual: jnp.ndarray  # (M,) the virtual-particle term of surface rows (eq. 13), else 0
    # (M,) int32 coarse cell of each unknown for the two-level preconditioner; None: Jacobi only
    aggregate: jnp.ndarray | None = None

    @property
    def diagonal(self):
        return jnp.sum(self.weight, axis=1) + self.virtual


class SolveInfo(NamedTuple):
    iterations: jnp.ndarray  # int32
    # true relative residual ||b - A x|| / ||b||, of x in the accumulation precision (`_pcg`)
    residual: jnp.ndarray


def dry_wall_rows(index, w_laplacian, n_fluid: int):
    """(M,) bool: the wall rows (ids n_fluid..M-1) with no fluid particle within the Laplacian
    radius, which `assemble(held=...)` holds at the atmosphere."""
    wet = jnp.any((index < n_fluid) & (w_laplacian > 0), axis=1)
    return (jnp.arange(index.shape[0]) >= n_fluid) & ~wet


def missing_neighbours(n_laplacian, n0_laplacian):
    """A row's missing neighbours n0 - n_i (0 where it has its full share): what eq. 13 puts on
    a surface row's diagonal as virtual particles, times its share of surface and the weight."""
    return jnp.maximum(n0_laplacian - n_laplacian, 0.0)


def assemble(index, w_laplacian, surface, n_laplacian, n0_laplacian, aggregate=None, held=None,
             virtual_weight: float = 1.0) -> PressureSystem:
    """-<lap p> rows of eqs. 12-14 (without the constant 2D/(n0 lambda)) for the M unknowns.

    `index` (M, K) holds neighbour ids of the full particle set; the unknowns are particles
    0..M-1 (fluid and wall). Ghost neighbours (ids >= M) are left out of the pressure equation
    (the caller closes those terms); they only complete number densities and stencils.
    A surface row gets the missing neighbours as virtual particles at p = 0:
    diagonal += n0 - n_i (eq. 13), times its share of surface `surface` (M,) (a flag as 0 / 1,
    or a fraction: Solver.method.surface_closure) and `virtual_weight` (a static float): above 1 the surface
    rows are held nearer the atmosphere (or, with Solver.method.surface_virtual_excess = "last_pressure",
    nearer their last pressure: the caller adds that to the right side), which keeps the
    projection loop's gain there under 2 (docs/method-choices.md, "A step stable at rest"); 1 is
    eq. 13 as written.

    `held` (M,) bool marks rows held at the atmosphere, p = 0 (dry wall rows): a held row keeps
    only a diagonal (n0, the scale of every other row's), and a neighbour of it sees it as a
    virtual particle at p = 0, its coupling moved onto the diagonal. The matrix stays symmetric
    and positive definite; the caller sets the held rows' right-hand side to 0.
    """
    m = index.shape[0]
    coupled = index < m
    local = jnp.where(coupled, index, jnp.arange(m)[:, None])
    weight = jnp.where(coupled, w_laplacian, 0.0)
    virtual = surface * (virtual_weight * missing_neighbours(n_laplacian, n0_laplacian))
    if held is not None:
        to_held = held[local] & coupled
        virtual = virtual + jnp.sum(jnp.where(to_held, weight, 0.0), axis=1)
        weight = jnp.where(to_held | held[:, None], 0.0, weight)
        virtual = jnp.where(held, jnp.asarray(n0_laplacian, virtual.dtype), virtual)
    return PressureSystem(local, weight, virtual, aggregate)


def matvec(system: PressureSystem, x):
    # the difference form keeps float32 round-off small for smooth x: diagonal * x minus the
    # neighbour sum cancels to a few digits, (x_i - x_j) does not, so float32 reaches a lower
    # residual (docs/method-choices.md, "The pressure solve")
    return jnp.sum(system.weight * (x[:, None] - gather(x, system.index)), axis=1) + system.virtual * x


def coarse_blocks(system: PressureSystem, n_slabs: int, slab_cells: int):
    """The coarse matrix P^T A P (P the 0/1 aggregation) as its blocks over slabs of
    `slab_cells` cells (`CoarseGrid.slabs`): the diagonal blocks C_ss and those below them,
    C_s,s-1 (each (n_slabs, B, B); the first slab's is zero). The blocks above are their
    transposes (A is symmetric), and no cells two slabs apart are coupled. An empty cell (the
    padding of the last slab too) gets a unit diagonal: it decouples."""
    agg = system.aggregate
    b = slab_cells
    size = n_slabs * b * b
    row = jnp.broadcast_to(agg[:, None], system.index.shape)
    col = agg[system.index]
    rs, rl, cs, cl = row // b, row % b, col // b, col % b
    at = (rs * b + rl) * b + cl
    weight = -system.weight
    # a pair in the slab before its row's goes below the diagonal; one in the slab after is
    # the transpose of its partner's, and left out (out of range: dropped)
    diagonal = jnp.zeros(size, weight.dtype).at[jnp.where(cs == rs, at, size)].add(weight, mode="drop")
    below = jnp.zeros(size, weight.dtype).at[jnp.where(cs == rs - 1, at, size)].add(weight, mode="drop")
    on_diagonal = jax.ops.segment_sum(system.diagonal, agg, n_slabs * b)
    empty = jax.ops.segment_sum(jnp.ones_like(system.virtual), agg, n_slabs * b) == 0
    on_diagonal = (on_diagonal + jnp.where(empty, 1.0, 0.0)).reshape(n_slabs, b)
    diagonal = diagonal.reshape(n_slabs, b, b) + on_diagonal[:, :, None] * jnp.eye(b, dtype=weight.dtype)
    return diagonal, below.reshape(n_slabs, b, b)


def coarse_factor(system: PressureSystem, n_slabs: int, slab_cells: int):
    """The block LDL^T factors of the coarse matrix (`coarse_blocks`): for each slab s the
    inverse of its Schur complement S_s = C_ss - G_s C_s,s-1^T and G_s = C_s,s-1 S_s-1^-1, from
    one pass over the slabs. `coarse_solve` applies C^-1 from them in two passes of small dense
    products: n_slabs B^2 work against the (n_slabs B)^2 of a dense inverse, and n_slabs B^3 to
    form against (n_slabs B)^3 / 3. One slab is the dense inverse. Zeros where a block's
    Cholesky fails in the working precision (the preconditioner is then Jacobi alone). Each
    inverse is formed as L^-T L^-1 from one triangular solve and a product, so that applying it
    is a product, not two triangular solves, which XLA's CPU runs slowly
    (benchmarks/results/step_profile.md)."""
    diagonal, below = coarse_blocks(system, n_slabs, slab_cells)
    eye = jnp.eye(slab_cells, dtype=diagonal.dtype)

    def slab(carry, blocks):
        previous_inverse, usable = carry
        d, e = blocks
        g = e @ previous_inverse
        chol = jnp.linalg.cholesky(d - g @ e.T)
        ok = jnp.all(jnp.isfinite(chol))
        l_inverse = solve_triangular(jnp.where(ok, chol, eye), eye, lower=True)
        inverse = l_inverse.T @ l_inverse
        return (inverse, usable & ok), (inverse, g)

    (_, usable), (inverse, lower) = lax.scan(slab, (jnp.zeros_like(eye), jnp.bool_(True)), (diagonal, below))
    return jnp.where(usable, inverse, 0.0), jnp.where(usable, lower, 0.0)


def coarse_solve(inverse, lower, r):
    """C^-1 r from `coarse_factor`'s factors ((n_slabs, B, B) each) for r of n_slabs B cells:
    y_s = r_s - G_s y_s-1 forward, x_s = S_s^-1 y_s - G_s+1^T x_s+1 back."""
    n_slabs, b = inverse.shape[:2]

    def forward(y, slab):
        g, r_s = slab
        y = r_s - g @ y
        return y, y

    _, y = lax.scan(forward, jnp.zeros(b, r.dtype), (lower, r.reshape(n_slabs, b)))

    def back(carried, slab):  # carried: G_s+1^T x_s+1
        s_inverse, g, y_s = slab
        x = s_inverse @ y_s - carried
        return x @ g, x

    _, x = lax.scan(back, jnp.zeros(b, r.dtype), (inverse, lower, y), reverse=True)
    return x.reshape(-1)


class CoarseSpace(NamedTuple):
    """The two-level preconditioner's coarse space, formed from one system (`coarse_space`; the
    step forms it at each neighbour-list rebuild and keeps it until the next): the aggregation P,
    the factors of the coarse matrix P^T A P (`coarse_factor`) and, for the deflation
    correction, A P."""

    inverse: jnp.ndarray  # (slabs, B, B): each slab's S_s^-1; zeros: not formed, or a Cholesky failed
    lower: jnp.ndarray  # (slabs, B, B): G_s of the block factorization
    aggregate: jnp.ndarray  # (M,) int32: the coarse cell of each unknown (the 0/1 P)
    # deflation only (else None): A P in the cell-offset layout, (A P)_{i, cells_oi} = coupling_oi,
    # with `cells` ((2 s + 1)^D, M) int32 the cells within s of row i's own (s: `CoarseGrid.reach`;
    # offset-major, so that each offset is one contiguous pass)
    cells: jnp.ndarray | None = None
    coupling: jnp.ndarray | None = None


def coarse_space(system: PressureSystem, grid: CoarseGrid, reach: int, deflation: bool = True) -> CoarseSpace:
    """The coarse space of `system`, whose `aggregate` holds the cells of `grid`, and whose
    couplings end within `reach` cells (`grid.reach(radius)`). With `deflation`, also A P, in
    the layout of the cells within `reach` cells of each row's own; without, the additive
    correction's space, without A P."""
    agg = system.aggregate
    inverse, lower = coarse_factor(system, *grid.slabs(reach))
    if not deflation:
        return CoarseSpace(inverse, lower, agg)
    shape = np.asarray(grid.shape)
    dim = len(shape)
    side = 2 * reach + 1
    offsets = np.stack(np.meshgrid(*[np.arange(-reach, reach + 1)] * dim, indexing="ij"), -1).reshape(-1, dim)
    code_strides = np.array([side ** (dim - 1 - d) for d in range(dim)], np.int32)
    at = grid.coordinates(agg)  # (M, D)
    # each pair's offset code (0 .. side^D - 1) from its row's cell; its couplings summed by code
    relative = jnp.clip(at[system.index] - at[:, None, :], -reach, reach) + reach
    code = jnp.sum(relative * code_strides, -1)
    m, width = system.index.shape[0], side**dim
    flat = (jnp.arange(m, dtype=jnp.int32)[:, None] * width + code).ravel()
    by_offset = jax.ops.segment_sum(system.weight.ravel(), flat, m * width).reshape(m, width)
    centre = (width - 1) // 2
    # (A P)_{i,c} = diagonal_i [a_i = c] - sum_k w_ik [a_jk = c]
    coupling = (-by_offset).at[:, centre].add(system.diagonal)
    neighbour = at[:, None, :] + offsets[None]
    inside = jnp.all((neighbour >= 0) & (neighbour < shape), -1)
    cells = jnp.where(inside, jnp.sum(jnp.clip(neighbour, 0, shape - 1) * grid.strides, -1), agg[:, None])
    return CoarseSpace(inverse, lower, agg, cells.astype(jnp.int32).T, jnp.where(inside, coupling, 0.0).T)


def unformed_space(grid: CoarseGrid, n_unknowns: int, reach: int, deflation: bool, dtype, lead=()) -> CoarseSpace:
    """A coarse space of `coarse_space`'s shapes (with leading axes `lead`, one per batch member)
    not formed yet: zero factors, which the step replaces at its first solve."""
    n_slabs, b = grid.slabs(reach)
    inverse = jnp.zeros((*lead, n_slabs, b, b), dtype)
    aggregate = jnp.zeros((*lead, n_unknowns), jnp.int32)
    if not deflation:
        return CoarseSpace(inverse, inverse, aggregate)
    width = (2 * reach + 1) ** len(grid.shape)
    return CoarseSpace(inverse, inverse, aggregate, jnp.zeros((*lead, width, n_unknowns), jnp.int32),
                       jnp.zeros((*lead, width, n_unknowns), dtype))


def preconditioner(system: PressureSystem, n_aggregates: int = 0, coarse: CoarseSpace | None = None):
    """z = M^-1 r: Jacobi, plus a coarse correction when the system carries aggregates or
    `coarse` is given (None: the additive correction on this very system's coarse space).

    Additive: z = D^-1 r + P C^-1 P^T r. Any SPD C serves (the sum of an SPD and a PSD term is
    SPD), so a C formed from an earlier system (the step keeps the one of the last neighbour-list
    rebuild) changes how many iterations CG takes, not where it stops.
    Deflation (`coarse` carries A P; the balancing form "BNN" of Tang, Nabben, Vuik & Erlangga,
    J. Sci. Comput. 39, 2009): z = (I - Q A) D^-1 (I - A Q) r + Q r, Q = P C^-1 P^T: the coarse
    part first, Jacobi on the residual it leaves, and that Jacobi step's coarse part taken back
    out. It is symmetric for any symmetric C and A (here both from the last rebuild) and
    positive definite for any SPD C, so CG keeps its guarantee with a kept coarse space (the
    cheaper one-sided forms are not symmetric; with a kept space they stalled CG at tight
    tolerances). It removes the smooth error rather than damping it: about a third fewer
    iterations, at two coarse products per iteration [choice: docs/method-choices.md,
    "Deflation"]."""
    inv_diag = 1.0 / system.diagonal
    if coarse is None:
        if system.aggregate is None or n_aggregates == 0:
            return lambda r: inv_diag * r
        # this system's own coarse matrix, as one slab (a dense inverse)
        coarse = CoarseSpace(*coarse_factor(system, 1, n_aggregates), system.aggregate)
    agg = coarse.aggregate
    n_cells = coarse.inverse.shape[0] * coarse.inverse.shape[1]

    def coarse_inverse(r_cells):
        return coarse_solve(coarse.inverse, coarse.lower, r_cells)

    def coarse_part(r):
        return coarse_inverse(jax.ops.segment_sum(r, agg, n_cells))

    if coarse.coupling is None:
        return lambda r: inv_diag * r + coarse_part(r)[agg]

    def deflated(r):
        y = coarse_part(r)  # C^-1 P^T r
        # A P y, and below P^T A z = (A P)^T z, from the cell-offset layout, one offset at a time
        # (a sum over the short offset axis vectorises badly on the CPU)
        a_py = sum(coarse.coupling[o] * y[coarse.cells[o]] for o in range(coarse.cells.shape[0]))
        z = inv_diag * (r - a_py)
        transposed = jax.ops.segment_sum((coarse.coupling * z).ravel(), coarse.cells.ravel(), n_cells)
        return z + (y - coarse_inverse(transposed))[agg]

    return deflated


def _pcg(system: PressureSystem, b, x0, tol, maxiter, restarts: int = 3, n_aggregates: int = 0,
         accumulate=None, coarse=None):
    """PCG from the best multiple of x0 (`solve`) by iterative refinement (residual replacement).

    Each pass corrects the current x by PCG on A d = r, r = b - A x the true residual, iterating
    on its recursive residual down to half the tolerance, and then recomputes the true residual.
    A pass that left it above `tol` (float32 round-off makes the recursive residual drift from
    the true one) is followed by another. Iterations of all passes count against `maxiter`.

    `accumulate` (None: the working precision of b) is the precision of x and of the true
    residual. float64 for a float32 system is mixed-precision refinement: the passes still
    iterate in float32, but the residual they correct is exact to float64, so the solve reaches
    tolerances below float32's floor (the float32 rounding of the exact solution already leaves
    a residual of a few 1e-6: benchmarks/results/float32_floor.md). The solution returned is x
    rounded to the working precision; the residual reported is that of x."""
    work = b.dtype
    acc = work if accumulate is None else jnp.dtype(accumulate)
    exact = system if acc == work else system._replace(weight=system.weight.astype(acc),
                                                        virtual=system.virtual.astype(acc))
    b_acc = b.astype(acc)
    precondition = preconditioner(system, n_aggregates, coarse)
    b_norm2 = jnp.sum(b_acc * b_acc)
    tiny = jnp.finfo(work).tiny
    goal2 = ((0.25 * tol**2) * b_norm2).astype(work)
    limit2 = (tol**2) * b_norm2

    def cg(y, r, k):
        """PCG from y, whose residual is r: A y = b or, from zero, A d = r."""
        z = precondition(r)
        rz = jnp.sum(r * z)

        def cond(state):
            _, r, _, _, k = state
            return (jnp.sum(r * r) > goal2) & (k < maxiter)

        def body(state):
            y, r, p, rz, k = state
            q = matvec(system, p)
            alpha = rz / jnp.maximum(jnp.sum(p * q), tiny)
            y = y + alpha * p
            r = r - alpha * q
            z = precondition(r)
            rz_new = jnp.sum(r * z)
            p = z + (rz_new / jnp.maximum(rz, tiny)) * p
            return y, r, p, rz_new, k + 1

        y, _, _, _, k = lax.while_loop(cond, body, (y, r, z, rz, k))
        return y, k

    def refine(x, k, r):
        if acc == work:  # the correction accumulates in x itself: CG restarted from x
            x, k = cg(x, r, k)
        else:  # the correction from zero in the working precision, added in float64
            r = r.astype(work)
            d, k = cg(jnp.zeros_like(r), r, k)
            x = x + d.astype(acc)
        true_r = b_acc - matvec(exact, x)
        return x, k, jnp.sum(true_r * true_r)

    def outer_cond(c):
        _, k, res2, passes = c
        return (res2 > limit2) & (k < maxiter) & (passes < restarts)

    def outer_body(c):
        x, k, _, passes = c
        x, k, res2 = refine(x, k, b_acc - matvec(exact, x))
        return x, k, res2, passes + 1

    # the start alpha x0, alpha = x0.b / x0.A x0 (see `solve`); its residual from the same product
    x = x0.astype(acc)
    a_x = matvec(exact, x)
    alpha = jnp.sum(x * b_acc) / jnp.maximum(jnp.sum(x * a_x), jnp.finfo(acc).tiny)
    x, k, res2 = refine(alpha * x, jnp.int32(0), b_acc - alpha * a_x)
    x, k, res2, _ = lax.while_loop(outer_cond, outer_body, (x, k, res2, jnp.int32(1)))
    residual = jnp.where(b_norm2 > 0, jnp.sqrt(res2 / jnp.maximum(b_norm2, jnp.finfo(acc).tiny)), 0.0)
    return x.astype(work), SolveInfo(k, residual.astype(work))


def solve(system: PressureSystem, b, x0, tol: float, maxiter: int, n_aggregates: int = 0, accumulate=None,
          coarse=None):
    """x with A x = b, differentiable by an adjoint solve (not by unrolling CG).

    `n_aggregates` (static) is the coarse grid's size when the system carries aggregates;
    `accumulate` (static) the precision of the refinement's residual and solution (`_pcg`);
    `coarse` the two-level preconditioner's `CoarseSpace` (`preconditioner`), None: the
    additive one of this system.

    The warm start x0 only changes where CG starts; it carries no derivative. The same solve
    serves the tangent and the adjoint (transpose) systems, whose right-hand sides have other
    directions and scales: each solve starts from the best multiple of x0 in the A-norm,
    alpha x0 with alpha = x0.b / x0.A x0, which is x0 itself for the pressure (b ~ A x0) and
    never a worse start than zero (starting the adjoint solve from x0 itself returns garbage
    when the cotangent is small against x0; tests/test_pressure.py)."""
    x0, coarse = lax.stop_gradient(x0), lax.stop_gradient(coarse)
    frozen = lax.stop_gradient(system)

    def _solve(mv, rhs):
        return _pcg(frozen, rhs, x0, tol, maxiter, n_aggregates=n_aggregates, accumulate=accumulate, coarse=coarse)

    return lax.custom_linear_solve(lambda v: matvec(system, v), b, _solve, symmetric=True, has_aux=True)


def dense_matrix(system: PressureSystem):
    """The assembled matrix as a dense array (tests and small diagnostics only)."""
    n = system.virtual.shape[0]
    a = jnp.zeros((n, n), system.weight.dtype).at[jnp.arange(n)[:, None], system.index].add(-system.weight)
    return a + jnp.diag(system.diagonal)
