"""The pressure system from a real neighbour list: SPD, CG equals a dense solve, and too few
iterations are reported, never returned quietly."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import cases, operators as ops, pressure as ppe, scene as sc
from jaxmps.checks import CG_FAILED
from jaxmps.coarse_grid import CoarseGrid, coarse_grid_for
from jaxmps.config import Solver
from jaxmps.neighbors import builder_for
from jaxmps.params import of_model
from jaxmps.simulation import Simulation
from jaxmps.step import make_model
from jaxmps.surface import free_surface


def system_of(case_name, precision="float32", preconditioner="jacobi"):
    """(scene, system, surface flags); with preconditioner="two-level" the system carries the
    aggregates of the solver's default coarse grid, and `coarse_size(scene, system)` says its size."""
    c = cases.get(case_name)
    s = c.build_scene()
    m = make_model(s, c.fluid, Solver().replace(precision=precision), c.time.dt)
    dtype = m.solver.dtype
    b = builder_for(s, m.solver)
    R = jnp.asarray(s.position, dtype)
    nb = b.allocate(R)
    l0 = s.l0
    pr = ops.pairs(R, nb.idx[: s.n_rows], l0, 2.1 * l0, 4.01 * l0, "improved")
    n = ops.number_density(pr.w_density)
    surface = free_surface(n / m.density_ref.n0, ops.surface_asymmetry(pr, m.density_ref, s.dimension), True,
                           m.solver, m.density_ref.surface_asymmetry)
    aggregate = _grid(s).aggregate(R[: s.n_rows]) if preconditioner == "two-level" else None
    return s, ppe.assemble(pr.index, pr.w_laplacian, surface, ops.number_density(pr.w_laplacian),
                           m.laplacian_ref.n0, aggregate), surface


def _grid(scene):
    return coarse_grid_for(scene, Solver().replace(preconditioner="two-level"))


def coarse_size(scene, system):
    return 0 if system.aggregate is None else _grid(scene).size


def test_system_is_symmetric_positive_definite():
    s, sys_, surface = system_of("still-water-2d")
    # the top fluid row and the walls above the water are surface; below it nothing but the ends
    # of the hexagonal packing's offset rows, which sit 0.82 l0 from the side walls' surface
    # among the walls' square lattice (the other rows 1.36 l0) and are flagged by eqs. 10-11
    x, z = s.position[: s.n_fluid].T
    top = z > z.max() - 0.5 * s.l0
    ends = np.minimum(x - x.min(), x.max() - x) < s.l0
    flagged = np.asarray(surface)[: s.n_fluid]
    assert flagged[top].all()
    assert not flagged[~top & ~ends].any()
    A = np.asarray(ppe.dense_matrix(sys_), float)
    np.testing.assert_allclose(A, A.T, atol=1e-6 * np.abs(A).max())
    assert np.linalg.eigvalsh(A).min() > 0


@pytest.mark.parametrize("preconditioner", ["jacobi", "two-level"])
@pytest.mark.parametrize("precision,tol", [("float32", 1e-5), ("float64", 1e-10)])
def test_cg_matches_dense_solve(precision, tol, preconditioner, rng):
    s, sys_, _ = system_of("still-water-2d", precision, preconditioner)
    dtype = sys_.weight.dtype
    b = jnp.asarray(rng.standard_normal(s.n_rows), dtype)
    x, info = jax.jit(lambda b: ppe.solve(sys_, b, jnp.zeros_like(b), tol, 2000, coarse_size(s, sys_)))(b)
    A = np.asarray(ppe.dense_matrix(sys_), float)
    x_dense = np.linalg.solve(A, np.asarray(b, float))
    assert float(info.residual) <= tol
    # error <= cond * residual; measured cond about 1e3 for this system
    err = np.linalg.norm(np.asarray(x, float) - x_dense) / np.linalg.norm(x_dense)
    assert err < 2e3 * tol, err
    assert 0 < int(info.iterations) < 2000


def _coarse_matrix_and_blocks(system, n_slabs, b):
    """(P^T A P with a unit diagonal on empty cells, dense; the same assembled from
    `pressure.coarse_blocks`' slab blocks, the blocks above the diagonal as the transposes of
    those below; the blocks below) for `n_slabs` slabs of `b` cells."""
    nc = n_slabs * b
    n = system.virtual.shape[0]
    P = np.zeros((n, nc))
    P[np.arange(n), np.asarray(system.aggregate)] = 1.0
    expect = P.T @ np.asarray(ppe.dense_matrix(system), float) @ P
    expect[np.diag_indices(nc)] += P.sum(axis=0) == 0
    diagonal, below = (np.asarray(x) for x in ppe.coarse_blocks(system, n_slabs, b))
    blocks = np.zeros((nc, nc))
    for k in range(n_slabs):
        blocks[k * b:(k + 1) * b, k * b:(k + 1) * b] = diagonal[k]
        if k:
            blocks[k * b:(k + 1) * b, (k - 1) * b:k * b] = below[k]
            blocks[(k - 1) * b:k * b, k * b:(k + 1) * b] = below[k].T
    return expect, blocks, below


def test_coarse_matrix_is_the_galerkin_product_and_saves_iterations(rng):
    """P^T A P assembled from pairs as blocks over slabs (`pressure.coarse_blocks`) equals the
    dense product with the 0/1 aggregation P, the slab factors solve it as a dense solve does
    (float64: to round-off), and the two-level preconditioner reaches the same residual in fewer
    iterations than Jacobi (this small tank, 20 cells: measured 27 against 39 iterations at tol
    1e-6; 25 against 120 at 8,362 unknowns, benchmarks/results/solver_speed.md)."""
    s, two, _ = system_of("still-water-2d", "float64", "two-level")
    grid = _grid(s)
    n_slabs, b = grid.slabs(grid.reach(4.01 * s.l0))
    assert n_slabs >= 3  # more than one slab: the blocks below the diagonal are exercised
    nc = n_slabs * b  # the grid's cells and the last slab's padding
    A = np.asarray(ppe.dense_matrix(two), float)
    expect, C, below = _coarse_matrix_and_blocks(two, n_slabs, b)
    assert not np.any(below[0])
    np.testing.assert_allclose(C, expect, rtol=0, atol=1e-10 * np.abs(A).max())
    r = rng.standard_normal(nc)
    x = np.asarray(ppe.coarse_solve(*ppe.coarse_factor(two, n_slabs, b), jnp.asarray(r)))
    np.testing.assert_allclose(x, np.linalg.solve(expect, r), rtol=0, atol=1e-10 * np.abs(np.linalg.solve(expect, r)).max())
    jac = two._replace(aggregate=None)
    b = jnp.asarray(A @ rng.standard_normal(s.n_rows) + rng.standard_normal(s.n_rows))
    _, info_j = ppe.solve(jac, b, jnp.zeros_like(b), 1e-6, 2000)
    x, info_t = ppe.solve(two, b, jnp.zeros_like(b), 1e-6, 2000, nc)
    assert float(info_t.residual) <= 1e-6 and float(info_j.residual) <= 1e-6
    assert int(info_t.iterations) < 0.8 * int(info_j.iterations), (int(info_t.iterations), int(info_j.iterations))


def test_the_slab_factors_solve_a_3d_coarse_matrix_whose_cells_are_narrower_than_the_radius(rng):
    """In 3D, with cells narrower than the coupling radius (reach 2: slabs two cells thick, and
    couplings two cells apart within a slab's neighbour), the slab blocks still hold all of
    P^T A P and the factors solve it as a dense solve does (float64, to 1e-10): the layout
    `CoarseGrid.slabs` promises is general, not the 2D grids' reach of 1. A random SPD system
    on scattered points: weights (1 - r / radius) within the radius, a positive diagonal excess."""
    jax.config.update("jax_enable_x64", True)  # as make_model does for a float64 run
    n, radius = 400, 0.25
    points = rng.uniform(0.0, 1.0, (n, 3))
    dist = np.linalg.norm(points[:, None] - points[None], axis=-1)
    near = (dist < radius) & ~np.eye(n, dtype=bool)
    k = int(near.sum(1).max())
    index = np.full((n, k), n, np.int32)
    weight = np.zeros((n, k))
    for i in range(n):
        j = np.nonzero(near[i])[0]
        index[i, :len(j)], weight[i, :len(j)] = j, 1.0 - dist[i, j] / radius
    grid = CoarseGrid((0.0, 0.0, 0.0), 0.2, (5, 5, 5))
    reach = grid.reach(radius)
    n_slabs, b = grid.slabs(reach)
    assert reach == 2 and (n_slabs, b) == (3, 50)  # the last slab padded with 25 empty cells
    system = ppe.PressureSystem(jnp.asarray(index), jnp.asarray(weight), jnp.asarray(rng.uniform(0.1, 1.0, n)),
                                grid.aggregate(jnp.asarray(points)))
    # pairs beyond the list's padding are the row itself with weight 0 (as assemble leaves them)
    system = system._replace(index=jnp.where(system.index < n, system.index, jnp.arange(n)[:, None]))
    nc = n_slabs * b
    C, blocks, _ = _coarse_matrix_and_blocks(system, n_slabs, b)
    np.testing.assert_allclose(blocks, C, rtol=0, atol=1e-12 * np.abs(C).max())
    r = rng.standard_normal(nc)
    x = np.asarray(ppe.coarse_solve(*ppe.coarse_factor(system, n_slabs, b), jnp.asarray(r)))
    exact = np.linalg.solve(C, r)
    np.testing.assert_allclose(x, exact, rtol=0, atol=1e-10 * np.abs(exact).max())


def test_the_deflation_correction_holds_a_p_and_saves_iterations(rng):
    """The coarse space's A P (cell-offset layout, `pressure.coarse_space`) equals the dense
    product A P, and the deflation correction reaches the same residual in fewer iterations
    than the additive one (this small tank: measured 17 against 21 at tol 1e-6 from zero; 13-14
    against 20 from a step's warm start in the 5,897- and 16,519-particle tanks,
    docs/method-choices.md, "Deflation"). float64: the products agree to round-off."""
    s, two, _ = system_of("still-water-2d", "float64", "two-level")
    grid = _grid(s)
    reach = grid.reach(4.01 * s.l0)
    space = ppe.coarse_space(two, grid, reach)
    A = np.asarray(ppe.dense_matrix(two), float)
    P = np.zeros((s.n_rows, grid.size))
    P[np.arange(s.n_rows), np.asarray(two.aggregate)] = 1.0
    AP = np.zeros_like(P)
    np.add.at(AP, (np.arange(s.n_rows)[None, :], np.asarray(space.cells)), np.asarray(space.coupling))
    np.testing.assert_allclose(AP, A @ P, rtol=0, atol=1e-12 * np.abs(A).max())
    b = jnp.asarray(A @ rng.standard_normal(s.n_rows) + rng.standard_normal(s.n_rows))
    _, additive = ppe.solve(two, b, jnp.zeros_like(b), 1e-6, 2000, grid.size,
                            coarse=ppe.coarse_space(two, grid, reach, deflation=False))
    x, deflated = ppe.solve(two, b, jnp.zeros_like(b), 1e-6, 2000, grid.size, coarse=space)
    assert float(deflated.residual) <= 1e-6 and float(additive.residual) <= 1e-6
    np.testing.assert_allclose(np.asarray(x), np.linalg.solve(A, np.asarray(b)), rtol=0,
                               atol=1e-6 * 2e3 * np.abs(np.linalg.solve(A, np.asarray(b))).max())
    assert int(deflated.iterations) < 0.9 * int(additive.iterations), (int(deflated.iterations),
                                                                      int(additive.iterations))


def test_a_run_is_the_same_with_either_preconditioner():
    """The preconditioner changes where CG goes, not where it stops: 50 steps of the still-water
    tank with the two-level and with the Jacobi preconditioner agree to the spread that cg_tol
    1e-5 itself allows (two solutions within tolerance differ by up to cond x tol, cond ~ 1e3:
    measured positions within 4.9e-3 l0, median 6e-5 l0; with the uncorrected operators
    7.6e-4 l0), and "auto" picks Jacobi for this 50-spacing-wide tank (two-level from 80 on).
    Pressure is compared as the bottom probe's mean over the last 20 steps: with gamma = 0.01 it
    oscillates from step to step by about 25% (docs/method-choices.md, "Still water"), and the
    amplitude of that mode in one step is not a property of the solve (measured: one step's
    pressures 1,267 and 2,669 Pa, the 20-step means 2.0% apart)."""
    c = cases.get("still-water-2d")
    s = c.build_scene()
    runs = {}
    for name in ("two-level", "jacobi", "auto"):
        m = make_model(s, c.fluid, Solver().replace(preconditioner=name), c.time.dt)
        r = Simulation(m, 50, c.build_probes(s)).run(n_steps=50)
        assert r.ok, r.message
        runs[name] = (np.asarray(r.state.position), np.asarray(r.probes["bottom-centre"]), m.terms["preconditioner"])
    assert runs["two-level"][2] == "two-level" and runs["auto"][2] == runs["jacobi"][2] == "jacobi"
    np.testing.assert_array_equal(runs["auto"][0], runs["jacobi"][0])
    moved = np.linalg.norm(runs["two-level"][0] - runs["jacobi"][0], axis=1) / s.l0
    assert moved.max() < 1e-2 and np.median(moved) < 5e-4, (moved.max(), np.median(moved))
    means = [runs[k][1][-20:].mean() for k in ("two-level", "jacobi")]
    assert means[0] == pytest.approx(means[1], rel=0.05), means


def test_too_few_iterations_are_reported(rng):
    s, sys_, _ = system_of("still-water-2d")
    b = jnp.asarray(rng.standard_normal(s.n_rows), jnp.float32)
    x, info = ppe.solve(sys_, b, jnp.zeros_like(b), 1e-6, 3)
    assert int(info.iterations) == 3
    assert float(info.residual) > 1e-2  # far from converged, and it says so


def test_run_stops_when_cg_does_not_converge():
    c = cases.get("still-water-2d")
    s = c.build_scene()
    m = make_model(s, c.fluid, Solver().replace(cg_maxiter=2), c.time.dt)
    r = Simulation(m, 10).run(n_steps=20)
    assert r.status == CG_FAILED
    assert "pressure solve did not converge" in r.message and "step 1 " in r.message
    assert "CG used all of solver.pressure.cg_maxiter = 2" in r.message, r.message
    assert int(r.state.step) == 0  # the last good state is the initial one
    np.testing.assert_array_equal(np.asarray(r.state.position), s.position.astype(np.float32))


@pytest.mark.parametrize("preconditioner", ["jacobi", "two-level"])
@pytest.mark.parametrize("scale", [1.0, 1e-12])
def test_adjoint_solve_is_right_whatever_the_warm_start(scale, preconditioner, rng):
    """The derivative of x(b) = A^-1 b, warm-started from a large x0, is A^-1 (cotangent) by
    reverse mode and by forward mode, also when the cotangent is tiny against x0: the adjoint
    solve used to start from x0 itself and returned the rest of x0 (a gradient of -2.6e21
    where forward mode gave 0.38, seen while fitting sigma to a drop)."""
    s, sys_, _ = system_of("still-water-2d", "float64", preconditioner)
    A = np.asarray(ppe.dense_matrix(sys_), float)
    b = jnp.asarray(rng.standard_normal(s.n_rows))
    x0 = jnp.asarray(np.linalg.solve(A, np.asarray(b)) * 1.01)  # the warm start of a real run
    c = jnp.asarray(rng.standard_normal(s.n_rows)) * scale
    f = lambda b: jnp.sum(c * ppe.solve(sys_, b, x0, 1e-12, 4000, coarse_size(s, sys_))[0])
    reverse = np.asarray(jax.grad(f)(b))
    expect = np.linalg.solve(A.T, np.asarray(c))
    np.testing.assert_allclose(reverse, expect, rtol=0, atol=1e-8 * np.abs(expect).max())
    forward = float(jax.jvp(f, (b,), (c / scale,))[1])
    assert forward == pytest.approx(float(np.dot(np.asarray(c / scale), expect)) , rel=1e-8)


def test_float64_residual_reaches_below_the_float32_floor(rng):
    """Mixed-precision refinement (Solver.pressure.residual_precision = "float64"): float32 CG passes
    correcting a float64 residual reach a tolerance the float32 solve cannot. On the float32
    system of the still-water tank (592 unknowns) with a smooth, hydrostatic-like solution, at tol
    1e-9: float32 alone measured 3.0e-8 (not reached), refined 3.9e-10. The floor grows with the
    system (2.3e-6 at 4,772 unknowns, benchmarks/results/float32_floor.md). The solution returned
    is the float32 rounding of the refined one: it matches the float64 dense solve of the same
    system to the rounding (measured 8.7e-8, bound 1e-6; the plain float32 solve's 8.6e-8:
    refinement certifies the residual, float32 cannot hold a better pressure)."""
    s, sys_, _ = system_of("still-water-2d")
    jax.config.update("jax_enable_x64", True)  # what make_model does for residual_precision="float64"
    z = np.asarray(s.position[: s.n_rows, 1])
    x_true = 10.0 * (0.2 - z) + 1e-3 * rng.standard_normal(s.n_rows)
    b = ppe.matvec(sys_, jnp.asarray(x_true, jnp.float32))
    x32, info32 = ppe.solve(sys_, b, jnp.zeros_like(b), 1e-9, 2000)
    x, info = ppe.solve(sys_, b, jnp.zeros_like(b), 1e-9, 2000, accumulate=jnp.float64)
    assert x.dtype == jnp.float32 and info.residual.dtype == jnp.float32
    A = np.asarray(ppe.dense_matrix(sys_), float)
    x_dense = np.linalg.solve(A, np.asarray(b, float))
    err = np.linalg.norm(np.asarray(x, float) - x_dense) / np.linalg.norm(x_dense)
    err32 = np.linalg.norm(np.asarray(x32, float) - x_dense) / np.linalg.norm(x_dense)
    assert float(info32.residual) > 1e-9  # float32 alone stops at its floor and says so
    assert float(info.residual) <= 1e-9
    assert err < 1e-6 and err32 < 1e-6, (err, err32)


def test_a_float32_run_with_a_float64_residual_reaches_any_tolerance():
    """cg_tol 1e-7 stops a float32 still-water run at its first step (the pressure solve did not
    converge: benchmarks/results/accuracy.md); with residual_precision = "float64" the same run
    completes, every step's residual within 1e-7, and the state stays float32."""
    c = cases.get("still-water-2d")
    s = c.build_scene()
    plain = Simulation(make_model(s, c.fluid, Solver().replace(cg_tol=1e-7), c.time.dt), 10).run(n_steps=10)
    assert plain.status == CG_FAILED, plain.message
    # at the floor, not out of iterations: the message names the setting that passes it
    assert 'residual_precision = "float64"' in plain.message, plain.message
    m = make_model(s, c.fluid, Solver().replace(cg_tol=1e-7, residual_precision="float64"), c.time.dt)
    assert m.terms["residual_precision"] == "float64" and m.terms["precision"] == "float32"
    r = Simulation(m, 10).run(n_steps=20)
    assert r.ok, r.message
    assert r.state.position.dtype == jnp.float32 and r.state.pressure.dtype == jnp.float32
    assert np.asarray(r.diagnostics["cg_residual"]).max() <= 1e-7


def test_coarse_cells_are_never_narrower_than_the_coupling_radius():
    """The grid's cells hold about `coarse_unknowns` unknowns but are no narrower than the
    Laplacian radius, so that the coarse matrix couples adjacent cells only (reach 1). A 3D tank
    at 8 unknowns a cell would want cells of about 3 spacings against a radius of 4.01: the floor
    binds and the reach stays 1; a 2D tank with head-room is above it and keeps its finer grid."""
    solver = Solver().replace(preconditioner="two-level")
    radius = solver.operators.re_laplacian * 0.01
    deep = sc.tank((0.8, 0.2, 0.3), 0.15, 0.01)
    wanted = (np.prod(np.asarray(deep.domain_hi) - np.asarray(deep.domain_lo)) * solver.pressure.coarse_unknowns
              / deep.n_rows) ** (1 / 3)
    assert wanted < radius  # the case the floor is for
    grid = coarse_grid_for(deep, solver)
    assert grid.cell >= radius and grid.reach(radius) == 1
    flat = sc.tank((1.0, 0.4), 0.2, 0.01, packing="hexagonal")
    grid = coarse_grid_for(flat, solver)
    assert grid.reach(radius) == 1
    assert flat.n_rows / grid.size == pytest.approx(solver.pressure.coarse_unknowns, rel=0.1)


def test_the_step_keeps_its_coarse_space_until_the_list_is_rebuilt():
    """The two-level solve's coarse space (step.State.coarse: aggregates, coarse inverse, A P) is
    formed at the first step and at every step whose neighbour list was rebuilt, and carried
    unchanged otherwise; a stale one is still a preconditioner, so every step's solve still
    meets cg_tol. A collapsing dam break at l0 = 0.02 m (the two-level solve forced: the tank is
    50 spacings wide) rebuilds its list every few tens of steps: 150 steps see both kinds."""
    c = cases.get("dam-break-2d").at_resolution(0.02)
    c = c.override({"solver.pressure.preconditioner": "two-level"})
    scene, model, _ = c.build_parts()
    sim = Simulation(model, 10)
    step = jax.jit(lambda st, nb: sim.step_fn(st, nb, of_model(model)))
    state = sim.initial_state()
    grid = coarse_grid_for(scene, model.solver)
    width = 3 ** scene.dimension  # cells at least the Laplacian radius wide: reach 1
    assert grid.reach(model.solver.operators.re_laplacian * scene.l0) == 1
    slabs = grid.slabs(1)
    assert state.coarse.inverse.shape == state.coarse.lower.shape == (slabs[0], slabs[1], slabs[1])
    assert not np.any(np.asarray(state.coarse.inverse))
    assert state.coarse.coupling.shape == state.coarse.cells.shape == (width, scene.n_rows)
    nbrs = sim.model.neighbors.allocate(state.position)
    kept = formed = 0
    for k in range(150):
        new, new_nbrs, diag = step(state, nbrs)
        assert float(diag.cg_residual) <= model.solver.pressure.cg_tol, k
        rebuilt = bool(jnp.any(new_nbrs.reference_position != nbrs.reference_position))
        same = [bool(jnp.array_equal(a, b)) for a, b in zip(new.coarse, state.coarse)]
        if k == 0 or rebuilt:
            # the factors and A P are new (the aggregates may not be: few particles change cells)
            assert not same[0] and not same[1] and not same[4], k
            assert np.all(np.diagonal(np.asarray(new.coarse.inverse), axis1=1, axis2=2) > 0), k
            formed += 1
        else:
            assert all(same), k
            kept += 1
        state, nbrs = new, new_nbrs
    assert formed >= 3 and kept >= 10, (formed, kept)
