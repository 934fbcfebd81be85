"""The neighbour-list builders: the sorted cell-list build (the default) against brute force and
against jax-md's, its row order, its rebuild rule and its overflow flag."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import scene as sc
from jaxmps.cell_list import CellNeighbors, outgrown
from jaxmps.config import Solver
from jaxmps.jaxmd_list import Neighbors
from jaxmps.neighbors import builder_for
from jaxmps.params import Fluid, of_model
from jaxmps.simulation import Simulation
from jaxmps.step import make_model


def disordered(dimension, l0, seed=0):
    """A tank's particles, the fluid shaken by 0.3 l0 (off any lattice: rows of every length)."""
    s = sc.tank((0.3, 0.2) if dimension == 2 else (0.12, 0.1, 0.12), 0.1 if dimension == 2 else 0.06, l0)
    r = np.array(s.position)
    rng = np.random.default_rng(seed)
    r[: s.n_fluid] += 0.3 * l0 * rng.uniform(-1, 1, size=(s.n_fluid, dimension))
    return s, jnp.asarray(r, jnp.float32)


def brute_force(r, radius):
    r = np.asarray(r, np.float64)
    d2 = ((r[:, None, :] - r[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    return [frozenset(np.flatnonzero(row < radius**2).tolist()) for row in d2]


@pytest.mark.parametrize("dimension, l0", [(2, 0.01), (3, 0.02)])
def test_sorted_build_finds_every_pair_in_order_and_as_jax_md(dimension, l0):
    """Every pair within the list radius (cutoff + skin) and no other, the pairs within the
    density radius plus the skin first, each part by distance; the same pair sets as jax-md's list. The margin: pairs
    within 1e-5 l0 of either radius may fall either side in float32."""
    s, r = disordered(dimension, l0)
    solver = Solver()
    b = builder_for(s, solver)
    assert b.__class__.__name__ == "CellListBuilder"
    nb = b.allocate(r)
    assert isinstance(nb, CellNeighbors) and not bool(nb.did_buffer_overflow)
    n = s.n_particles
    idx = np.asarray(nb.idx)
    rc, rd = b.cutoff + b.skin, b.density_cutoff + b.skin
    rr = np.asarray(r, np.float64)
    for i, row in enumerate(idx):
        ids = row[row < n]
        assert np.all(row[len(ids):] == n)  # padding at the end
        d = np.linalg.norm(rr[ids] - rr[i], axis=1)
        near = d < rd
        # the near pairs first (the rows ordered), all within the density slots, then the rest
        # by distance (to the key's 1/2047 of the list radius), so that the Laplacian slots hold
        # every pair within the Laplacian radius plus half the skin
        k = int(near.sum())
        assert near[:k].all() and k <= nb.density_slots
        assert np.all(np.diff(d[k:]) > -rc / 2047) and np.all(np.diff(d[:k]) > -rc / 2047)
        assert np.all(d[nb.laplacian_slots:] > b.cutoff + 0.5 * b.skin - 1e-5 * l0)
    expected = brute_force(r, rc)
    found = [frozenset(row[row < n].tolist()) for row in idx]
    edge = [frozenset(j for j in (e ^ f) if abs(np.linalg.norm(rr[j] - rr[i]) - rc) > 1e-5 * l0)
            for i, (e, f) in enumerate(zip(expected, found))]
    assert not any(edge)
    jm = builder_for(s, solver.replace(neighbor_list="jax-md"))
    other = jm.allocate(r)
    assert isinstance(other, Neighbors)
    assert [frozenset(row[row < n].tolist()) for row in np.asarray(other.idx)] == found


def test_sorted_update_rebuilds_at_half_the_skin_and_flags_overflow():
    """The list is kept while every particle moved less than half the skin and rebuilt past it
    (as jax-md's); a rebuild whose rows or windows no longer fit sets the sticky overflow flag."""
    s, r = disordered(2, 0.01)
    b = builder_for(s, Solver())
    nb = b.allocate(r)
    small = r.at[0].add(jnp.asarray([0.45 * b.skin, 0.0], r.dtype))
    kept = b.update(small, nb)
    assert np.array_equal(np.asarray(kept.reference_position), np.asarray(nb.reference_position))
    large = r.at[0].add(jnp.asarray([0.55 * b.skin, 0.0], r.dtype))
    rebuilt = b.update(large, nb)
    assert np.array_equal(np.asarray(rebuilt.reference_position), np.asarray(large))
    assert not bool(rebuilt.did_buffer_overflow)
    cramped = nb.set(window=2)
    assert bool(b.update(large, cramped).did_buffer_overflow)
    few = nb.set(idx=nb.idx[:, :10])
    assert bool(b.update(large, few).did_buffer_overflow)
    # sticky: a later update that fits keeps the flag
    flagged = b.update(large, cramped)
    assert bool(b.update(large, flagged.set(window=nb.window)).did_buffer_overflow)
    # a row whose Laplacian slots no longer hold its pairs is rebuilt before half the skin, and a
    # rebuild whose rows hold more pairs within the Laplacian radius than the slots overflows
    assert not bool(outgrown(small, nb, b.laplacian_rows, b.cutoff))
    tight = nb.set(laplacian_slots=nb.density_slots)
    assert bool(outgrown(small, tight, b.laplacian_rows, b.cutoff))
    again = b.update(small, tight)
    assert np.array_equal(np.asarray(again.reference_position), np.asarray(small))
    assert bool(again.did_buffer_overflow)


def test_a_run_with_either_builder_is_the_same():
    """A dam break's first 60 steps (rebuilds on the way), float64: the sorted build and jax-md's
    list give the same run to round-off (their rows list the same pairs in another order:
    1e-9 m bound on positions, measured 6e-16 m)."""
    s = sc.box((0.4, 0.3), (((0.0, 0.0), (0.1, 0.2)),), 0.01)
    runs = {}
    for name in ("sorted", "jax-md"):
        m = make_model(s, Fluid(), Solver().replace(precision="float64", cg_tol=1e-11, neighbor_list=name), 5e-4)
        r = Simulation(m, 20).run(n_steps=60)
        assert r.ok
        runs[name] = np.asarray(r.state.position)
    moved = np.abs(runs["sorted"] - np.asarray(s.position)).max()
    assert moved > 0.5 * 0.5 * 0.01  # the particles moved past half the skin: the lists rebuilt
    np.testing.assert_allclose(runs["sorted"], runs["jax-md"], rtol=0, atol=1e-9)


def test_a_domain_too_wide_for_the_sort_key_is_refused_with_the_way_out():
    """The sort key is an int32 (row of cells x 2^16 + position along the long axis): a domain
    of more rows than that holds is refused, naming the setting and its alternative."""
    from jaxmps.cell_list import CellListBuilder
    with pytest.raises(ValueError, match="solver.neighbors.neighbor_list: 'sorted' cannot key .* use solver.neighbors.neighbor_list"):
        CellListBuilder(0.01, 0.005, 0.001, np.zeros(3), np.array([10.0, 10.0, 10.0]), 1.25)


def test_the_step_on_the_laplacian_slots_is_the_step_on_all():
    """A dam break (rebuilds on the way), float64, 120 steps: the step that reads only the
    leading Laplacian slots (the default; the list rebuilds before a pair beyond them comes
    within the Laplacian radius) equals the step on all K slots (the same sums over fewer zero
    terms, 1e-12 m bound), and at the end the leading slots hold every coupling."""
    import jax
    s = sc.box((0.4, 0.3), (((0.0, 0.0), (0.1, 0.2)),), 0.01)
    m = make_model(s, Fluid(), Solver().replace(precision="float64", cg_tol=1e-11), 5e-4)
    sim = Simulation(m, 20)
    state = sim.init_fn()
    nb = sim.model.neighbors.allocate(state.position)
    k = int(nb.idx.shape[1])
    assert nb.density_slots < nb.laplacian_slots < k  # 25 / 62 / 85 slots at this spacing
    physics = of_model(m)
    step = jax.jit(lambda st, n: sim.step_fn(st, n, physics)[:2])
    runs = {}
    for name, slots in (("leading", nb.laplacian_slots), ("all", k)):
        st, n = state, nb.set(laplacian_slots=slots)
        for _ in range(120):
            st, n = step(st, n)
        assert not bool(n.did_buffer_overflow)
        runs[name] = np.asarray(st.position)
        if name == "leading":
            from jaxmps import operators as ops
            pr = ops.pairs(st.position, n.idx[:s.n_rows], 0.01, 0.021, 0.0401, m.solver.operators.kernel)
            assert not bool(jnp.any(pr.w_laplacian[:, n.laplacian_slots:] > 0))
    assert np.abs(runs["all"] - np.asarray(s.position)).max() > 0.25 * 0.01  # it flowed past rebuilds
    np.testing.assert_allclose(runs["leading"], runs["all"], rtol=0, atol=1e-12)
