"""What every build of the neighbour list is made of (`ListGeometry`): its radii, the box its
cells cover and its capacity rule. The builds themselves: `cell_list.py` (the default) and
`jaxmd_list.py`; `neighbors.py` picks one for a scene."""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class ListGeometry:
    """What every builder of the list is made of: radii (m), the box its cells cover (from
    `origin`, size `box`) and the capacity over the count at allocation."""

    cutoff: float
    density_cutoff: float
    skin: float
    origin: np.ndarray
    box: np.ndarray
    capacity_multiplier: float
    # the rows whose leading `laplacian_slots` must hold every pair within the Laplacian radius
    # (the pressure rows: fluid and wall); None: all rows
    laplacian_rows: int | None = None

    def inside_domain(self, position, xp=np):
        """Whether each position is inside the box the cell list covers."""
        o = self.origin.astype(position.dtype)
        return xp.all((position > o) & (position < o + self.box.astype(position.dtype)), axis=-1)
