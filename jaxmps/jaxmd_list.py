"""jax-md's Dense neighbour list (`solver.neighbors.neighbor_list = "jax-md"`), with the layout every
build of the list shares (the default build is `cell_list.py`):

One Dense (N x K) list at the larger (Laplacian) radius serves both radii. Each row is ordered
at every rebuild so that the pairs within the density radius plus the skin come first: until
the next rebuild no pair moves by more than the skin, so the first `density_slots` columns hold
every pair within the density radius, and the operators at that radius (number density,
surface detection, corrective matrix, divergence, gradient) read those columns only [choice:
benchmarks/results/step_cost.md]. A row with more such pairs than `density_slots` at a rebuild
sets the overflow flag, and the host reallocates as for any overflow.
jax-md's cell list needs positions inside [0, box), so positions are shifted by the scene's
lower domain corner; free space means displacements need no wrapping.
"""
from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np

from .list_geometry import ListGeometry


def _jax_md(*names):
    """jax-md's modules `names`, imported without running the package's __init__, which imports
    every jax-md module (energies, rigid bodies, neural networks and e3nn) and evaluates jax
    programs at import time: most of a run's start-up (benchmarks/results/startup.md) for the
    two modules used here. A stand-in package object is in sys.modules only while they load; a
    later `import jax_md` runs the real __init__, which reuses the loaded modules."""
    if "jax_md" in sys.modules:
        return [importlib.import_module(f"jax_md.{n}") for n in names]
    spec = importlib.util.find_spec("jax_md")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("jaxmps needs jax-md (pip install jax-md)")
    stand_in = types.ModuleType("jax_md")
    stand_in.__path__ = list(spec.submodule_search_locations)
    sys.modules["jax_md"] = stand_in
    try:
        return [importlib.import_module(f"jax_md.{n}") for n in names]
    finally:
        del sys.modules["jax_md"]


partition, space = _jax_md("partition", "space")


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class Neighbors:
    """A jax-md Dense list whose rows put the density-radius pairs first (see the module text).

    `density_slots` is static (it sets array shapes); `density_overflow` is a sticky flag."""

    wide: partition.NeighborList
    density_overflow: jnp.ndarray
    density_slots: int

    def tree_flatten(self):
        return (self.wide, self.density_overflow), self.density_slots

    @classmethod
    def tree_unflatten(cls, density_slots, children):
        return cls(*children, density_slots)

    @property
    def idx(self):
        return self.wide.idx

    @property
    def reference_position(self):
        return self.wide.reference_position

    @property
    def did_buffer_overflow(self):
        return self.wide.did_buffer_overflow | self.density_overflow

    @property
    def laplacian_slots(self):
        """The leading slots that hold every pair within the Laplacian radius: all of them here
        (jax-md's rows are not ordered by distance; cell_list.py's are)."""
        return int(self.wide.idx.shape[-1])

    def snapshot(self) -> dict:
        """What `NeighborBuilder.restore` needs to rebuild this list exactly."""
        wide = self.wide
        return {"idx": np.asarray(wide.idx), "reference_position": np.asarray(wide.reference_position),
                "cell_list_capacity": int(wide.cell_list_capacity or 0), "max_occupancy": int(wide.max_occupancy),
                "density_slots": int(self.density_slots)}

    def set(self, **kw):
        """As jax-md's `NeighborList.set`, plus `density_slots`; a new `idx` sets the row
        capacity (`max_occupancy`) to its width."""
        slots = kw.pop("density_slots", self.density_slots)
        if "idx" in kw:
            kw.setdefault("max_occupancy", int(kw["idx"].shape[1]))
        return Neighbors(self.wide.set(**kw) if kw else self.wide, self.density_overflow, slots)


@dataclasses.dataclass(frozen=True, eq=False)
class NeighborBuilder(ListGeometry):
    """Allocation (host) and update (jit) of jax-md's neighbour list of one scene."""

    def _fns(self, dtype):
        # one set of functions per builder and dtype: they are static metadata of the list, so
        # lists from separate allocations stack (batches) and share compiled code
        cache = self.__dict__.setdefault("_fn_cache", {})
        key = np.dtype(dtype).name
        if key not in cache:
            cache[key] = self._make_fns(dtype)
        return cache[key]

    def _make_fns(self, dtype):
        displacement, _ = space.free()
        return partition.neighbor_list(
            displacement, np.asarray(self.box, dtype), r_cutoff=self.cutoff, dr_threshold=self.skin,
            capacity_multiplier=self.capacity_multiplier, format=partition.NeighborListFormat.Dense)

    def allocate(self, position, extra_capacity: int = 0):
        """Allocate on the host (not jittable); capacity = count * multiplier + extra, at each
        radius."""
        fns = self._fns(position.dtype)
        wide = fns.allocate(position - self.origin.astype(position.dtype), extra_capacity=int(extra_capacity))
        near = int(np.max(np.asarray(self._near(wide)[1]), initial=0))
        slots = min(int(np.ceil(near * self.capacity_multiplier)) + int(extra_capacity), int(wide.idx.shape[1]))
        return self._ordered(Neighbors(wide, jnp.asarray(False), max(slots, 1)))

    def allocate_batch(self, positions, extra_capacity: int = 0):
        """One list per member with a shared capacity (the worst member's) and cell capacity,
        stacked along the batch axis."""
        lists = [self.allocate(jnp.asarray(p), extra_capacity=extra_capacity) for p in positions]
        k = max(capacity(n) for n in lists)
        cells = max(int(n.wide.cell_list_capacity or 0) for n in lists)
        lists = [self.allocate(jnp.asarray(p), extra_capacity=extra_capacity + k - capacity(n))
                 for p, n in zip(positions, lists)]
        # jax-md builds new cell-list functions per allocation; equal parameters make them
        # interchangeable, and one shared set is what lets the lists stack as a pytree
        slots = max(n.density_slots for n in lists)
        lists = [n.set(cell_list_capacity=cells or None, max_occupancy=k, cell_list_fn=lists[0].wide.cell_list_fn,
                       density_slots=slots) for n in lists]
        return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *lists)

    def update(self, position, neighbors, batch_axis: str | None = None):
        """Update inside jit; shapes are kept, an overflow sets a sticky flag. A rebuild (jax-md
        rebuilds when a particle moved half the skin) orders the new rows.

        Under `jax.vmap` a `lax.cond` whose predicate differs between members becomes a select
        that evaluates both branches, so every member would pay a rebuild every step. With
        `batch_axis` (the name of the vmap axis the step runs under) the batch first asks, as one
        scalar, whether any member is near the rebuild threshold (98% of it, so never later than
        jax-md's own test); only then does each member
        take jax-md's update, which rebuilds exactly the members that need it. A member's list,
        and so its run, is the same as alone."""
        shifted = position - self.origin.astype(position.dtype)

        def per_member(n):
            wide = n.wide.update(shifted)
            new = Neighbors(wide, n.density_overflow, n.density_slots)
            rebuilt = jnp.any(wide.reference_position != n.wide.reference_position)
            return jax.lax.cond(rebuilt, self._ordered, lambda m: m, new)

        if batch_axis is None:
            return per_member(neighbors)
        moved2 = jnp.max(jnp.sum((shifted - neighbors.wide.reference_position) ** 2, axis=-1))
        near = (moved2 > 0.98 * (0.5 * self.skin) ** 2).astype(jnp.int32)
        any_member = jax.lax.psum(near, batch_axis) > 0
        return jax.lax.cond(any_member, per_member, lambda n: n, neighbors)

    def _near(self, wide):
        """Per pair slot: whether it lies within the density radius plus the skin at the list's
        reference positions; per row: how many do."""
        ref = wide.reference_position
        n = ref.shape[0]
        valid = wide.idx < n
        j = jnp.where(valid, wide.idx, jnp.arange(wide.idx.shape[0])[:, None])
        d2 = jnp.sum((ref[j] - ref[: wide.idx.shape[0], None, :]) ** 2, axis=-1)
        near = valid & (d2 < (self.density_cutoff + self.skin) ** 2)
        return near, jnp.sum(near, axis=1)

    def _ordered(self, neighbors: Neighbors) -> Neighbors:
        """Rows reordered so that their near pairs (`_near`) come first, order otherwise kept."""
        wide = neighbors.wide
        near, count = self._near(wide)
        order = jnp.argsort(~near, axis=1, stable=True)
        idx = jnp.take_along_axis(wide.idx, order, axis=1)
        overflow = neighbors.density_overflow | jnp.any(count > neighbors.density_slots)
        return Neighbors(wide.set(idx=idx), overflow, neighbors.density_slots)

    def restore(self, position, saved: dict):
        """The list `snapshot` saved, rebuilt exactly: its pairs, its reference positions and
        the cell-list and row capacities (a list allocated afresh would differ in capacity and
        so in the order of the pairs in a row, and a run continued with it would differ from
        the uninterrupted one in the last float32 digits)."""
        nbrs = self.allocate(position)
        wide = nbrs.wide.set(idx=jnp.asarray(saved["idx"]), reference_position=jnp.asarray(saved["reference_position"]),
                             cell_list_capacity=int(saved["cell_list_capacity"]),
                             max_occupancy=int(saved["max_occupancy"]))
        if "density_slots" not in saved:  # a file from before the ordered rows: order them now
            return self._ordered(Neighbors(wide, jnp.asarray(False), nbrs.density_slots))
        return Neighbors(wide, jnp.asarray(False), int(saved["density_slots"]))


def capacity(neighbors) -> int:
    return int(neighbors.idx.shape[1])
