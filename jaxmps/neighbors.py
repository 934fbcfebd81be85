"""Neighbour lists: allocated on the host, updated inside jit. `builder_for(scene, solver)` is
the scene's build (a `list_geometry.ListGeometry` with `allocate`, `update` and `restore`): the
sorted cell list of `cell_list.py` (the default) or, with `solver.neighbors.neighbor_list = "jax-md"`,
jax-md's Dense list (`jaxmd_list.py`). A model owns its scene's build (`step.Model.neighbors`),
and `allocate(model, state, headroom)` makes a list for a state.
"""
from __future__ import annotations

import numpy as np

from .cell_list import CellListBuilder
from .jaxmd_list import NeighborBuilder, capacity

__all__ = ["builder_for", "allocate", "capacity", "snapshot"]


def builder_for(scene, solver):
    """The builder `solver.neighbors.neighbor_list` names for this scene."""
    l0, ops, nb = scene.l0, solver.operators, solver.neighbors
    density = ops.re_density * l0
    cutoff = max(ops.re_laplacian * l0, density)
    skin = nb.neighbor_skin * l0
    origin = np.asarray(scene.domain_lo, float) - (cutoff + skin)
    box = np.asarray(scene.domain_hi, float) + (cutoff + skin) - origin
    if nb.neighbor_list == "sorted":
        return CellListBuilder(cutoff, density, skin, origin, box, nb.capacity_multiplier, scene.n_rows)
    return NeighborBuilder(cutoff, density, skin, origin, box, nb.capacity_multiplier)


def allocate(model, state, headroom: int = 0):
    """A neighbour list for `state` (host, not jittable), with `headroom` extra slots in every
    row for the motion the host cannot react to (a rollout); a batched state (a leading member
    axis) gets one list per member with a shared capacity."""
    if np.ndim(state.step) == 0:
        return model.neighbors.allocate(state.position, extra_capacity=headroom)
    return model.neighbors.allocate_batch(np.asarray(state.position), headroom)


def snapshot(neighbors) -> dict:
    """What the builder's `restore` needs to rebuild this list exactly (host arrays and ints)."""
    return neighbors.snapshot()
