"""The regular grid the two-level preconditioner aggregates the pressure unknowns on: cells of
about `coarse_unknowns` unknowns each, no narrower than the coupling radius, at most
`coarse_max_cells` (and `coarse_face_cells` across the first axis); `pressure.coarse_space`
forms the coarse space on it."""
from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class CoarseGrid:
    """The aggregates of the two-level preconditioner: a regular grid of `shape` cells of side
    `cell` from `origin`; the unknowns inside one cell are one coarse unknown (static)."""

    origin: tuple
    cell: float
    shape: tuple

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    def reach(self, radius: float) -> int:
        """How many cells a pair at most `radius` apart can lie apart along an axis."""
        return max(1, math.ceil(radius / self.cell))

    def slabs(self, reach: int) -> tuple[int, int]:
        """(slabs, cells a slab): the grid cut across its first axis into slabs `reach` cells
        thick (the last one padded with empty cells), so that cells coupled within `reach` lie
        in the same or adjacent slabs and the coarse matrix is block tridiagonal. Cells are
        numbered first axis major (`aggregate`), so slab s holds cells s B .. (s + 1) B - 1."""
        return math.ceil(self.shape[0] / reach), reach * math.prod(self.shape[1:])

    @property
    def strides(self) -> np.ndarray:
        """(D,) int32: cells are numbered first axis major, cell (c_0, .., c_D-1) is sum c_d strides_d."""
        return np.array([math.prod(self.shape[d + 1:]) for d in range(len(self.shape))], np.int32)

    def aggregate(self, position):
        """(M,) int32 cell of each position (clipped into the grid)."""
        c = jnp.floor((position - jnp.asarray(self.origin, position.dtype)) / self.cell).astype(jnp.int32)
        c = jnp.clip(c, 0, jnp.asarray(self.shape, jnp.int32) - 1)
        return jnp.sum(c * self.strides, axis=-1).astype(jnp.int32)

    def coordinates(self, cell):
        """(..., D) int32 grid coordinates of cell numbers `cell` (`aggregate`'s inverse)."""
        return jnp.stack([(cell // s) % n for s, n in zip(self.strides, self.shape)], -1)


def coarse_grid(domain_lo, domain_hi, n_unknowns: int, unknowns_per_cell: float, max_cells: int,
                max_face_cells: int | None = None, min_cell: float = 0.0) -> CoarseGrid:
    """Cells of about `unknowns_per_cell` unknowns (averaged over the whole domain, head-room
    included), at most `max_cells` of them and at most `max_face_cells` across the first axis
    (a slab's cells per cell of thickness, `CoarseGrid.slabs`: forming the factors costs about
    cells x slab cells^2, which in 3D would grow as cells^7/3), and no narrower than `min_cell`
    (the coupling radius: a narrower cell couples to cells two away, which makes the slabs
    twice as thick and A P's cell-offset layout 5^D wide instead of 3^D). Cells larger than
    asked keep more unknowns each, and CG then needs more iterations."""
    lo, hi = np.asarray(domain_lo, float), np.asarray(domain_hi, float)
    extent = hi - lo
    cell = float((np.prod(extent) * unknowns_per_cell / max(n_unknowns, 1)) ** (1.0 / len(extent)))
    cell = max(cell, float(min_cell))

    def shape(h):
        return tuple(int(max(1, math.ceil(e / h))) for e in extent)

    def too_many(s):
        return math.prod(s) > max_cells or (max_face_cells is not None and math.prod(s[1:]) > max_face_cells)

    while too_many(shape(cell)):
        cell *= 1.05
    return CoarseGrid(tuple(float(v) for v in lo), cell, shape(cell))


def coarse_grid_for(scene, solver) -> CoarseGrid | None:
    """The scene's coarse grid when `solver` asks for the two-level preconditioner, else None."""
    width = float(np.max(np.asarray(scene.domain_hi) - np.asarray(scene.domain_lo))) / scene.l0
    if not solver.two_level(width):
        return None
    p = solver.pressure
    return coarse_grid(scene.domain_lo, scene.domain_hi, scene.n_rows, p.coarse_unknowns, p.coarse_max_cells,
                       p.coarse_face_cells, solver.operators.re_laplacian * scene.l0)
