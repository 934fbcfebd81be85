"""Neighbour lists from jax-md: allocated on the host, updated inside jit.

One Dense (N x K) list at the larger (Laplacian) radius serves both radii; the number
density and gradient radius is a distance mask on it [choice: measured in benchmarks].
jax-md's cell list needs positions inside [0, box), so positions are shifted by the scene's
lower domain corner; free space means displacements need no wrapping.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from jax_md import partition, space


@dataclasses.dataclass(frozen=True, eq=False)
class NeighborBuilder:
    """Allocation (host) and update (jit) of the neighbour list of one scene."""

    cutoff: float
    skin: float
    origin: np.ndarray
    box: np.ndarray
    capacity_multiplier: float

    @classmethod
    def for_scene(cls, scene, solver) -> "NeighborBuilder":
        l0 = scene.l0
        cutoff = max(solver.re_laplacian, solver.re_density) * l0
        skin = solver.neighbor_skin * l0
        margin = cutoff + skin
        origin = np.asarray(scene.domain_lo, float) - margin
        box = np.asarray(scene.domain_hi, float) + margin - origin
        return cls(cutoff, skin, origin, box, solver.capacity_multiplier)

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
        """Allocate on the host (not jittable); capacity = count * multiplier + extra."""
        fns = self._fns(position.dtype)
        return fns.allocate(position - self.origin.astype(position.dtype), extra_capacity=int(extra_capacity))

    def update(self, position, neighbors):
        """Update inside jit; shapes are kept, an overflow sets a sticky flag."""
        return neighbors.update(position - self.origin.astype(position.dtype))

    def restore(self, position, saved: dict):
        """The list `snapshot` saved, rebuilt exactly: its pairs, its reference positions and
        the cell-list and row capacities (a list allocated afresh would differ in capacity and
        so in the order of the pairs in a row, and a run continued with it would differ from
        the uninterrupted one in the last float32 digits)."""
        import jax.numpy as jnp
        nbrs = self.allocate(position)
        return nbrs.set(idx=jnp.asarray(saved["idx"]), reference_position=jnp.asarray(saved["reference_position"]),
                        cell_list_capacity=int(saved["cell_list_capacity"]), max_occupancy=int(saved["max_occupancy"]))

    def inside_domain(self, position, xp=np):
        """Whether each position is inside the box the cell list covers."""
        o = self.origin.astype(position.dtype)
        return xp.all((position > o) & (position < o + self.box.astype(position.dtype)), axis=-1)


def snapshot(neighbors) -> dict:
    """What `NeighborBuilder.restore` needs to rebuild this list exactly (host arrays and ints)."""
    return {"idx": np.asarray(neighbors.idx), "reference_position": np.asarray(neighbors.reference_position),
            "cell_list_capacity": int(neighbors.cell_list_capacity or 0), "max_occupancy": int(neighbors.max_occupancy)}


def capacity(neighbors) -> int:
    return int(neighbors.idx.shape[1])
