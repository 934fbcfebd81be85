"""A sorted cell-list build of the Dense neighbour list (the default; jax-md's is one setting
away, `solver.neighbors.neighbor_list = "jax-md"`).

The particles are sorted by a key that is their cell in all axes but the longest, then their
coordinate along the longest (quantised to 16 bits): the particles of one row of cells along that
axis are then contiguous and ordered along it. A particle's candidates are, for each of the
(2 s + 1)^(D-1) rows of cells around it (cells of side (cutoff + skin) / s, s = `split`), the
contiguous run of that row within (cutoff + skin) of it along the long axis: two binary searches.
Each run is read through a fixed window of `window` slots; distances are computed once; the pairs
within the density radius plus the skin go first, the rest after, each by distance, by one sort
of a packed key per row. So the first `laplacian_slots` columns hold the pairs within the
Laplacian radius at the build, and `update` keeps it so: it rebuilds when a particle has moved
half the skin (as jax-md) or when a pair beyond them has come within the Laplacian radius (one
gather of the tail's positions), so the viscous term and the pressure equation read those
columns alone (62 of 85 in 2D). A rebuild whose rows have more such pairs than
`laplacian_slots` sets the overflow flag, and the host reallocates.
jax-md instead reads 3^D cells of side cutoff + skin, each through the cell capacity, computes
every distance twice and compacts by a scatter, which takes several times longer
(benchmarks/results/neighbor_build.md, docs/method-choices.md).

The pair order within a row depends only on the positions, not on the capacities: a list
reallocated with more room lists the same pairs in the same order.
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from .list_geometry import ListGeometry
from .operators import gather, listed

# the Laplacian slots' room at allocation, in skins: pairs within the Laplacian radius plus this
# much are counted (docs/method-choices.md, "The Laplacian-radius operators on the leading slots")
LAPLACIAN_MARGIN = 0.5
QUANTUM = 1 << 16  # steps of the long axis in the sort key
# the packed sort key of a row's candidates: bit 30 "not within the density radius plus the skin",
# bits 19-29 the distance quantised over the list radius (2047: not a pair), bits 0-18 the candidate
CANDIDATE_BITS, DISTANCE_LEVELS = 19, 2047


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class CellNeighbors:
    """A Dense list (N x K) whose rows put the density-radius pairs first, then the rest by
    distance. `window`, `density_slots` and `laplacian_slots` are static; `overflow` is a sticky
    flag (a row, a window, the density or the Laplacian slots were too small at a rebuild: the
    host reallocates)."""

    idx: jnp.ndarray
    reference_position: jnp.ndarray
    overflow: jnp.ndarray
    window: int
    density_slots: int
    laplacian_slots: int

    def tree_flatten(self):
        return (self.idx, self.reference_position, self.overflow), (self.window, self.density_slots,
                                                                      self.laplacian_slots)

    @classmethod
    def tree_unflatten(cls, static, children):
        return cls(*children, *static)

    @property
    def did_buffer_overflow(self):
        return self.overflow

    def set(self, **kw):
        return dataclasses.replace(self, **kw)

    def snapshot(self) -> dict:
        """What `CellListBuilder.restore` needs to rebuild this list exactly."""
        return {"idx": np.asarray(self.idx), "reference_position": np.asarray(self.reference_position),
                "window": int(self.window), "density_slots": int(self.density_slots),
                "laplacian_slots": int(self.laplacian_slots)}


def outgrown(position, neighbors: CellNeighbors, rows: int | None, cutoff: float):
    """Whether a pair beyond some row's `laplacian_slots` lies within the Laplacian radius
    `cutoff` at `position` (the first `rows` rows): then those slots no longer hold all its pairs."""
    idx = neighbors.idx[:rows]
    if neighbors.laplacian_slots >= idx.shape[1]:
        return jnp.asarray(False)
    n = position.shape[0]
    tail = idx[:, neighbors.laplacian_slots:]
    reach = jnp.sum((gather(position, jnp.minimum(tail, n - 1)) - position[: idx.shape[0], None, :]) ** 2, axis=-1)
    return jnp.any(listed(tail, n) & (reach < cutoff**2))


def layout(geometry, split: int):
    """The sort key's layout for a builder's box: the long axis, the other axes, the cell side, the
    grid across, its strides, the stencil's row offsets, the long axis's quantisation and reach."""
    d = len(geometry.box)
    long = int(np.argmax(geometry.box))
    lead = [a for a in range(d) if a != long]
    side = (geometry.cutoff + geometry.skin) / split
    grid = np.maximum(1, np.ceil(geometry.box[lead] / side).astype(np.int64))
    if np.prod(grid) * QUANTUM >= 2**31:
        raise ValueError(f"solver.neighbors.neighbor_list: 'sorted' cannot key {int(np.prod(grid))} rows of cells "
                         f"(the domain is too many spacings across for its int32 sort key, at most "
                         f"{2**31 // QUANTUM}); use solver.neighbors.neighbor_list = \"jax-md\"")
    strides = np.array([int(np.prod(grid[k + 1:])) for k in range(d - 1)], np.int32)
    offsets = np.stack(np.meshgrid(*[np.arange(-split, split + 1)] * (d - 1), indexing="ij"),
                       -1).reshape(-1, d - 1).astype(np.int32)
    scale = (QUANTUM - 1) / float(geometry.box[long])
    reach = int(math.ceil((geometry.cutoff + geometry.skin) * scale)) + 1
    return long, lead, side, grid.astype(np.int32), strides, offsets, scale, reach


@dataclasses.dataclass(frozen=True, eq=False)
class CellListBuilder(ListGeometry):
    """Allocation (host) and update (jit) of the sorted cell-list build of one scene; the same
    interface as `jaxmd_list.NeighborBuilder`."""

    split: int = 3  # cells per list radius: 3 reads fewer candidates than 2 in 3D (the benchmark)

    def __post_init__(self):
        self._layout()  # a domain the sort key cannot hold is refused when the builder is made

    def _layout(self):
        return layout(self, self.split)

    def _runs(self, x):
        """Sort order, and per particle and row of cells the run [start, stop) of sorted ids."""
        long, lead, side, grid, strides, offsets, scale, reach = self._layout()
        cell = jnp.clip(jnp.floor(x[:, lead] / side).astype(jnp.int32), 0, grid - 1)
        q = jnp.clip(jnp.floor(x[:, long] * scale).astype(jnp.int32), 0, QUANTUM - 1)
        key = jnp.sum(cell * strides, axis=-1) * QUANTUM + q
        order = jnp.argsort(key, stable=True).astype(jnp.int32)
        sorted_key = key[order]
        rows = cell[:, None, :] + offsets[None]
        inside = jnp.all((rows >= 0) & (rows < grid), axis=-1)
        row = jnp.sum(jnp.clip(rows, 0, grid - 1) * strides, axis=-1) * QUANTUM
        start = jnp.searchsorted(sorted_key, row + jnp.maximum(q - reach, 0)[:, None], side="left")
        stop = jnp.searchsorted(sorted_key, row + jnp.minimum(q + reach, QUANTUM - 1)[:, None], side="right")
        return order, start.astype(jnp.int32), jnp.where(inside, stop, start).astype(jnp.int32)

    def _candidates(self, x, window):
        """(N, C) candidate ids, their squared distances, and whether each lies within the list
        radius / the density radius (plus the skin); the longest run."""
        n = x.shape[0]
        order, start, stop = self._runs(x)
        slot = start[..., None] + jnp.arange(window, dtype=jnp.int32)
        valid = (slot < stop[..., None]).reshape(n, -1)
        j = order[jnp.minimum(slot, n - 1)].reshape(n, -1)
        d2 = jnp.sum((x[j] - x[:, None, :]) ** 2, axis=-1)
        other = valid & (j != jnp.arange(n, dtype=jnp.int32)[:, None])
        within = other & (d2 < (self.cutoff + self.skin) ** 2)
        near = within & (d2 < (self.density_cutoff + self.skin) ** 2)
        return j, d2, within, near, jnp.max(stop - start)

    def _build(self, x, window: int, capacity: int, density_slots: int, laplacian_slots: int):
        """(idx (N, capacity), overflow) at positions x (shifted into the box)."""
        n = x.shape[0]
        j, d2, within, near, longest = self._candidates(x, window)
        c = j.shape[1]
        level = jnp.floor(jnp.sqrt(d2) / (self.cutoff + self.skin) * DISTANCE_LEVELS).astype(jnp.int32)
        level = jnp.where(within, jnp.clip(level, 0, DISTANCE_LEVELS - 1), DISTANCE_LEVELS)
        key = ((~near).astype(jnp.int32) << 30) | (level << CANDIDATE_BITS) | jnp.arange(c, dtype=jnp.int32)[None, :]
        packed = jnp.sort(key, axis=1)[:, :capacity]
        unused = (1 << 30) | (DISTANCE_LEVELS << CANDIDATE_BITS)
        if packed.shape[1] < capacity:  # fewer candidates than slots: pad
            packed = jnp.pad(packed, ((0, 0), (0, capacity - packed.shape[1])), constant_values=unused)
        pair = ((packed >> CANDIDATE_BITS) & DISTANCE_LEVELS) < DISTANCE_LEVELS
        idx = jnp.where(pair, jnp.take_along_axis(j, packed & ((1 << CANDIDATE_BITS) - 1), axis=1), n)
        count, count_near = jnp.sum(within, axis=1), jnp.sum(near, axis=1)
        count_laplacian = jnp.sum(within & (d2 < self.cutoff**2), axis=1)[: self.laplacian_rows]
        overflow = (longest > window) | jnp.any(count > capacity) | jnp.any(count_near > density_slots) | jnp.any(
            count_laplacian > laplacian_slots)
        return idx.astype(jnp.int32), overflow

    def _jit(self, name, static=()):
        """One compiled function per builder: allocations (a start, an overflow, every member of
        a batch) reuse it instead of tracing again."""
        cache = self.__dict__.setdefault("_jit_cache", {})
        if name not in cache:
            cache[name] = jax.jit(getattr(self, name), static_argnums=static)
        return cache[name]

    def _shifted(self, position):
        return position - self.origin.astype(position.dtype)

    def sizes(self, position, extra_capacity: int = 0):
        """(window, capacity, density slots, Laplacian slots) for these positions: the counts
        times the capacity multiplier, plus `extra_capacity` (host); the Laplacian slots are the
        most pairs a pressure row has within the Laplacian radius plus `LAPLACIAN_MARGIN` skins,
        plus 2."""
        x = self._shifted(jnp.asarray(position))
        _, start, stop = self._jit("_runs")(x)
        longest = int(np.max(np.asarray(stop - start), initial=1))
        window = int(math.ceil(longest * self.capacity_multiplier)) + int(extra_capacity)
        _, d2, within, near, _ = self._jit("_candidates", (1,))(x, longest)
        m = self.capacity_multiplier

        def most(mask):  # the most pairs a row has in `mask`
            return int(np.max(np.asarray(jnp.sum(mask, 1)), initial=1))

        capacity = int(math.ceil(most(within) * m)) + int(extra_capacity)
        slots = int(math.ceil(most(near) * m)) + int(extra_capacity)
        # little head-room: between rebuilds a row that outgrows them makes `update` rebuild; only a
        # rebuilt row with more pairs within the Laplacian radius overflows
        room = LAPLACIAN_MARGIN * self.skin
        laplacian = most(within[: self.laplacian_rows] & (d2[: self.laplacian_rows] < (self.cutoff + room) ** 2)) + 2 + int(
            extra_capacity)
        return (max(window, 1), max(capacity, 1), max(min(slots, capacity), 1),
                max(min(max(laplacian, slots), capacity), 1))

    def allocate(self, position, extra_capacity: int = 0, sizes=None):
        """Allocate on the host (not jittable); `sizes` (window, capacity, density slots,
        Laplacian slots) overrides the counted ones (a batch shares the worst member's)."""
        position = jnp.asarray(position)
        window, capacity, slots, laplacian = self.sizes(position, extra_capacity) if sizes is None else sizes
        idx, overflow = self._jit("_build", (1, 2, 3, 4))(self._shifted(position), window, capacity, slots, laplacian)
        return CellNeighbors(idx, position, overflow, window, slots, laplacian)

    def allocate_batch(self, positions, extra_capacity: int = 0):
        """One list per member with the worst member's sizes, stacked along a leading axis."""
        sizes = np.max([self.sizes(p, extra_capacity) for p in positions], axis=0)
        lists = [self.allocate(p, sizes=tuple(int(s) for s in sizes)) for p in positions]
        return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *lists)

    def _rebuild(self, position, n: CellNeighbors):
        idx, overflow = self._build(self._shifted(position), n.window, n.idx.shape[1], n.density_slots,
                                    n.laplacian_slots)
        return CellNeighbors(idx, position, n.overflow | overflow, n.window, n.density_slots, n.laplacian_slots)

    def update(self, position, neighbors: CellNeighbors, batch_axis: str | None = None):
        """Inside jit: rebuild once a particle moved half the skin since the last build (as
        jax-md) or a row's Laplacian slots no longer hold its pairs (`outgrown`), shapes kept, an
        overflow sets the sticky flag. With `batch_axis` the batch decides once, as in
        `jaxmd_list.NeighborBuilder.update`."""
        moved2 = jnp.max(jnp.sum((position - neighbors.reference_position) ** 2, axis=-1))
        due = (moved2 > (0.5 * self.skin) ** 2) | outgrown(position, neighbors, self.laplacian_rows, self.cutoff)

        def per_member(n):
            return jax.lax.cond(due, lambda m: self._rebuild(position, m), lambda m: m, n)

        if batch_axis is None:
            return per_member(neighbors)
        any_member = jax.lax.psum(due.astype(jnp.int32), batch_axis) > 0
        return jax.lax.cond(any_member, per_member, lambda m: m, neighbors)

    def restore(self, position, saved: dict):
        """The list `snapshot` saved: its pairs, reference positions and sizes."""
        idx = jnp.asarray(saved["idx"])
        if "window" not in saved:  # a file of the jax-md builder: a list built afresh
            return self.allocate(position)
        # a file from before the Laplacian slots: all of them (the operators read every slot)
        return CellNeighbors(idx, jnp.asarray(saved["reference_position"]), jnp.asarray(False), int(saved["window"]),
                             int(saved["density_slots"]), int(saved.get("laplacian_slots", idx.shape[1])))
