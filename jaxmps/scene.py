"""Particle scenes: tanks, closed boxes with fluid blocks, and free bodies, in 2D and 3D.

All scenes live on one lattice of spacing l0 whose cells are centred at (i + 1/2) l0, so a
fluid region [0, L] holds L/l0 particles per axis and a wall layer sits at -l0/2: the wall's
effective surface is the plane midway between the wall layer and the first fluid layer,
which keeps the fluid volume equal to the region's volume.
The fluid may instead be close-packed (lattice.py): hexagonally in 2D (`packing="hexagonal"`),
face-centred cubic in 3D (`packing="fcc"`), in layers parallel to the floor, half a layer above
it, one particle per l0^D (a tank's layers are rounded to its depth). Walls and ghosts stay on
the square lattice. Why: a square lattice under pressure has a negative shear stiffness in the
MPS pair forces, the close packings do not (docs/method-choices.md, "A step stable at rest").
The last axis is vertical (y in 2D, z in 3D); gravity points along -e_last.
A tank or box built with `walls="planes"` has no wall or ghost particles: its walls are planes
(`Scene.planes`, walls.py) at the region's faces, and the fluid's region is the tank itself.
"""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from . import lattice
from .walls import Planes

WALL_MODELS = ("particles", "planes")

FLUID, WALL, GHOST = 0, 1, 2
KIND_NAMES = {FLUID: "fluid", WALL: "wall", GHOST: "ghost"}


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """Initial particle set. Arrays are numpy; the solver converts them once."""

    position: np.ndarray  # (N, D) metres
    kind: np.ndarray  # (N,) int8: FLUID, WALL, GHOST
    l0: float
    domain_lo: np.ndarray  # (D,) lower corner of the region particles may occupy
    domain_hi: np.ndarray  # (D,) upper corner (includes head-room above an open top)
    ghost_source: np.ndarray  # (N,) index of the wall particle a ghost takes its pressure from; -1 else
    still_level: float | None = None  # height of the still free surface, when the scene has one
    name: str = "scene"
    # the fluid's lattice (lattice.PACKINGS); the reference values are computed on the same
    packing: str = "square"
    # the walls as planes (walls.Planes) where the scene has no wall particles for them; None:
    # its walls, if any, are particles
    planes: Planes | None = None

    @property
    def dimension(self) -> int:
        return self.position.shape[1]

    @property
    def spacing(self) -> float:
        """The fluid lattice's nearest-neighbour distance (l0 for the square one)."""
        return lattice.spacing(self.packing, self.l0)

    @property
    def n_fluid(self) -> int:
        return self.count(FLUID)

    @property
    def n_rows(self) -> int:
        """Fluid and wall particles: the ones with pressure-equation rows (they come first)."""
        return int((self.kind != GHOST).sum())

    @property
    def n_particles(self) -> int:
        return self.position.shape[0]

    @property
    def walls(self) -> str:
        """How the scene's walls are modelled: "planes", "particles", or "none" (a free body)."""
        if self.planes is not None:
            return "planes"
        return "particles" if self.n_particles > self.n_fluid else "none"

    def count(self, kind: int) -> int:
        return int((self.kind == kind).sum())

    def __post_init__(self):
        k = np.asarray(self.kind)
        if (np.diff(k) < 0).any():
            raise ValueError("scene: particles must be ordered fluid, wall, ghost")

    def __repr__(self) -> str:
        return (f"Scene({self.name!r}, D={self.dimension}, l0={self.l0}, fluid={self.count(FLUID)}, "
                f"wall={self.count(WALL)}, ghost={self.count(GHOST)})")


def _cells(lo_index, hi_index):
    """Integer lattice indices c with lo <= c < hi per axis, as an (M, D) array."""
    axes = [np.arange(a, b) for a, b in zip(lo_index, hi_index)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))


def _check_walls(walls: str):
    if walls not in WALL_MODELS:
        raise ValueError(f"scene.walls: {walls!r} is not one of {WALL_MODELS}")


def _check_multiple(name: str, value: float, l0: float) -> int:
    n = value / l0
    if value <= 0 or abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise ValueError(f"{name}: {value} m is not a positive multiple of l0 = {l0} m")
    return int(round(n))


def _boundary(cells_inside: np.ndarray, closed_top: bool, wall_layers: int, ghost_layers: int):
    """Wall and ghost layers around the box of cells [0, n) per axis (n = cells_inside).

    A cell's layer is its Chebyshev distance to the box; an open top adds no layers above.
    """
    D = len(cells_inside)
    thick = wall_layers + ghost_layers
    lo = [-thick] * D
    hi = [n + thick for n in cells_inside]
    if not closed_top:
        hi[-1] = cells_inside[-1]
    c = _cells(lo, hi)
    n = np.asarray(cells_inside)
    below = np.maximum(-c, 0)
    above = np.maximum(c - (n - 1), 0)
    layer = np.maximum(below, above).max(axis=1)
    keep = layer > 0
    c, layer = c[keep], layer[keep]
    kind = np.where(layer <= wall_layers, WALL, GHOST).astype(np.int8)
    return c, kind


def _nearest_wall(cells: np.ndarray, kind: np.ndarray, reach: int) -> np.ndarray:
    """For each ghost, the index of the nearest wall cell (lattice search up to `reach`)."""
    source = np.full(len(kind), -1, dtype=np.int64)
    ghosts = np.nonzero(kind == GHOST)[0]
    walls = np.nonzero(kind == WALL)[0]
    if len(ghosts) == 0:
        return source
    if len(walls) == 0:
        raise ValueError("ghost particles need wall particles to take their pressure from")
    D = cells.shape[1]
    base = cells.min(axis=0) - reach
    span = cells.max(axis=0) + reach - base + 1
    def key(c):
        k = np.zeros(len(c), dtype=np.int64)
        for a in range(D):
            k = k * int(span[a]) + (c[:, a] - base[a])
        return k
    wall_keys = key(cells[walls])
    order = np.argsort(wall_keys)
    sorted_keys = wall_keys[order]
    offsets = np.array(list(itertools.product(range(-reach, reach + 1), repeat=D)))
    offsets = offsets[np.argsort((offsets**2).sum(axis=1), kind="stable")]
    best = np.full(len(ghosts), -1, dtype=np.int64)
    for off in offsets:
        todo = best < 0
        if not todo.any():
            break
        k = key(cells[ghosts[todo]] + off)
        pos = np.clip(np.searchsorted(sorted_keys, k), 0, len(sorted_keys) - 1)
        hit = sorted_keys[pos] == k
        idx = np.nonzero(todo)[0]
        best[idx[hit]] = walls[order[pos[hit]]]
    if (best < 0).any():
        raise ValueError("a ghost particle has no wall particle within reach")
    source[ghosts] = best
    return source


def _assemble(fluid_position, boundary_cells, boundary_kind, l0, domain_lo, domain_hi, still_level, name,
              ghost_layers, packing="square"):
    # fluid first, then wall, then ghost: the solver computes rows only for the prefix of
    # particles that needs them (ghosts need no neighbour rows of their own)
    order = np.argsort(boundary_kind, kind="stable")
    cells, kind = boundary_cells[order], boundary_kind[order]
    source = _nearest_wall(cells, kind, reach=ghost_layers + 1)
    nf = len(fluid_position)
    source = np.concatenate([np.full(nf, -1, np.int64), np.where(source >= 0, source + nf, -1)])
    position = np.concatenate([np.asarray(fluid_position, float), (cells + 0.5) * l0])
    kind = np.concatenate([np.full(nf, FLUID, np.int8), kind])
    return Scene(position, kind, float(l0), np.asarray(domain_lo, float), np.asarray(domain_hi, float),
                 source, still_level, name, packing)


def _with_planes(fluid, planes, l0, domain_lo, domain_hi, still_level, name, packing) -> Scene:
    """A scene of fluid particles alone whose walls are `planes`."""
    fluid = np.asarray(fluid, float)
    n = len(fluid)
    return Scene(fluid, np.full(n, FLUID, np.int8), float(l0), np.asarray(domain_lo, float),
                 np.asarray(domain_hi, float), np.full(n, -1, np.int64), still_level, name, packing, planes)


def tank(size, depth: float, l0: float, *, headroom: float | None = None, wall_layers: int = 1,
         ghost_layers: int = 2, name: str = "tank", packing: str = "square", walls: str = "particles") -> Scene:
    """Open-top rectangular tank of inner `size` (width[, length], height), filled to `depth`.

    One wall layer and two ghost layers on the bottom and the sides. `headroom` (default: the
    tank height) is the free space kept above the open top for splashes. (An initial wave is
    given as a velocity field, `setup.initial_velocity`, which keeps the spacing exact.)
    A close packing (hexagonal, fcc) keeps its lattice of one particle per l0^D with
    round(depth / layer) layers, within half a layer of `depth`, centred on the tank's middle.
    The still level (`Scene.still_level`) on wall particles is the fluid's volume over the floor's
    area, the level it settles to once it fills the tank: `depth` for the square lattice; for a
    close packing within a few per cent of it (its layers keep half a pitch clear of the side
    walls). On planes it is the level as packed (whole layers): the planes continue the lattice
    through the walls, so the packing at rest is already at equilibrium and does not spread. Wave
    probes take their zero from their own reading of the still water, not from it (`probes`).
    (Rows fitted to the depth by squeezing the lattice put its third shell, 2 spacings, inside
    the density radius and were measured unstable: docs/method-choices.md.)
    `walls="planes"`: no wall or ghost particles; the floor and the sides are planes
    (`walls.py`), the fluid's region is the tank itself.
    """
    _check_walls(walls)
    lattice.check(packing, len(size))
    size = tuple(float(s) for s in size)
    if len(size) not in (2, 3):
        raise ValueError(f"size: {size} must have 2 (2D) or 3 (3D) entries, the last the height")
    if depth > size[-1]:
        raise ValueError(f"depth: {depth} m is above the tank height {size[-1]} m")
    n = [_check_multiple(f"size[{a}]", s, l0) for a, s in enumerate(size)]
    nd = _check_multiple("depth", depth, l0)
    if packing != "square":
        a, b = lattice.spacing(packing, l0), lattice.layer(packing, l0)
        level = max(1, int(round(depth / b))) * b  # whole layers
        # centred: the layers mirror-symmetric about the tank's middle, as the square lattice's are
        origin = (*(0.5 * s - 0.25 * a for s in size[:-1]), 0.0)
        # on planes every lattice point inside the tank is fluid (the walls hold the rest of the
        # lattice, so the fluid fills the tank's width on average); wall particles keep it clear
        fluid = lattice.layered_points(packing, np.zeros(len(size)), (*size[:-1], level), l0, origin=origin,
                                       clear=0.0 if walls == "planes" else None)
    else:
        origin, level = (0.0,) * len(size), depth
        fluid = (_cells([0] * len(n), n[:-1] + [nd]) + 0.5) * l0
    headroom = size[-1] if headroom is None else float(headroom)
    still_level = len(fluid) * l0 ** len(size) / float(np.prod(size[:-1]))
    if walls == "planes":
        planes = Planes(tuple([0.0] * len(size)), (*size[:-1], None), packing=packing, origin=tuple(origin))
        return _with_planes(fluid, planes, l0, np.zeros(len(n)), np.array([*size[:-1], size[-1] + headroom]),
                            float(level), name, packing)
    bc, bk = _boundary(n, closed_top=False, wall_layers=wall_layers, ghost_layers=ghost_layers)
    thick = (wall_layers + ghost_layers) * l0
    lo = np.full(len(n), -thick)
    hi = np.array([s + thick for s in size])
    hi[-1] = size[-1] + headroom
    return _assemble(fluid, bc, bk, l0, lo, hi, still_level, name, ghost_layers, packing)


def box(size, blocks, l0: float, *, wall_layers: int = 1, ghost_layers: int = 2, name: str = "box",
        packing: str = "square", walls: str = "particles") -> Scene:
    """Closed box of inner `size` holding rectangular fluid `blocks` [(lo, hi), ...] (dam break).
    A close packing is one lattice (one particle per l0^D) anchored at the box's corner.
    `walls="planes"`: its six (2D: four) walls are planes, no wall particles."""
    _check_walls(walls)
    lattice.check(packing, len(size))
    size = tuple(float(s) for s in size)
    n = [_check_multiple(f"size[{a}]", s, l0) for a, s in enumerate(size)]
    fluid = []
    for b, (lo, hi) in enumerate(blocks):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        if lo.shape != (len(n),) or hi.shape != (len(n),):
            raise ValueError(f"blocks[{b}]: corners must have {len(n)} coordinates")
        if (lo < -1e-12).any() or (hi > np.asarray(size) + 1e-12).any() or (hi <= lo).any():
            raise ValueError(f"blocks[{b}]: {lo.tolist()}..{hi.tolist()} is not inside the box 0..{list(size)}")
        if packing != "square":
            fluid.append(lattice.layered_points(packing, lo, hi, l0, origin=np.zeros(len(n)),
                                                clear=0.0 if walls == "planes" else None))
        else:
            fluid.append((_cells([int(round(v / l0)) for v in lo], [int(round(v / l0)) for v in hi]) + 0.5) * l0)
    # blocks may overlap: each lattice point once (found on positions rounded to 1e-9 l0; kept
    # as built, in sorted order)
    fluid = np.concatenate(fluid)
    fluid = fluid[np.unique(np.round(fluid / (1e-9 * l0)), axis=0, return_index=True)[1]]
    if walls == "planes":
        planes = Planes(tuple([0.0] * len(size)), tuple(size), packing=packing)
        return _with_planes(fluid, planes, l0, np.zeros(len(n)), np.array(size), None, name, packing)
    bc, bk = _boundary(n, closed_top=True, wall_layers=wall_layers, ghost_layers=ghost_layers)
    thick = (wall_layers + ghost_layers) * l0
    lo = np.full(len(n), -thick)
    hi = np.array(size) + thick
    return _assemble(fluid, bc, bk, l0, lo, hi, None, name, ghost_layers, packing)


def free_body(inside, extent, l0: float, *, margin: float | None = None, name: str = "drop",
              packing: str = "square") -> Scene:
    """Fluid particles of the lattice whose positions satisfy `inside(x) -> bool array`,
    searched within `extent` = (lo, hi); no walls. `margin` is the free space kept around it.
    The square lattice has cells centred at (i + 1/2) l0; a close packing (one particle per
    l0^D) has a particle at the origin and is symmetric about every axis through it."""
    lo, hi = np.asarray(extent[0], float), np.asarray(extent[1], float)
    lattice.check(packing, len(lo))
    if packing != "square":
        a, b = lattice.spacing(packing, l0), lattice.layer(packing, l0)
        # anchored so that the layer k = 0 passes through the origin with a point on it
        points = lattice.layered_points(packing, lo - a, hi + a, l0,
                                        origin=(*[-0.25 * a] * (len(lo) - 1), -0.5 * b))
    else:
        points = (_cells(np.floor(lo / l0).astype(int), np.ceil(hi / l0).astype(int)) + 0.5) * l0
    keep = np.asarray(inside(points), bool)
    if not keep.any():
        raise ValueError("free_body: no lattice point lies inside the shape")
    margin = (hi - lo).max() if margin is None else margin
    return _assemble(points[keep], np.zeros((0, len(lo)), int), np.zeros(0, np.int8), l0,
                     lo - margin, hi + margin, None, name, 2, packing)
