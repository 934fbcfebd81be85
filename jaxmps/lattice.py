"""The fluid's lattices: the square (cubic) one of spacing l0, and the layered close packings, the
2D hexagonal and the 3D face-centred cubic lattice, each with one particle per l0^D.

A layered packing is a stack of layers parallel to the floor, each a square lattice of `pitch`
(a row of points in 2D), `layer` apart, alternate layers offset by half a pitch along every
horizontal axis: in 2D that is the hexagonal lattice (layer = sqrt(3)/2 pitch), in 3D the
face-centred cubic one with its (100) planes horizontal (layer = pitch / sqrt(2)); in both the
nearest-neighbour distance is the pitch. Why close packings: under the MPS pair forces of a held
pressure the square and cubic lattices have a negative shear stiffness, the hexagonal and
face-centred cubic ones do not (docs/method-choices.md, "A step stable at rest"; in 3D the fcc
packing did not make the step stable, and it is not the stable scheme's: "3D: the fcc packing").
Walls and ghosts stay on the square lattice of l0 (scene.py).
"""
from __future__ import annotations

import numpy as np

PACKINGS = ("square", "hexagonal", "fcc")
DIMENSION = {"hexagonal": 2, "fcc": 3}  # the one dimension each layered packing exists in
# the hexagonal lattice with one particle per l0^2, in units of l0: its row spacing and its
# nearest-neighbour distance (HEX_ROW * 2 / sqrt(3) = 1.0746)
HEX_ROW = 0.75 ** 0.25
HEX_SPACING = HEX_ROW * 2.0 / np.sqrt(3.0)
# the face-centred cubic lattice with one particle per l0^3 (pitch^3 / sqrt(2) = l0^3): its
# nearest-neighbour distance 2^(1/6) = 1.1225 and its layer spacing 2^(-1/3) = 0.7937, in l0
FCC_SPACING = 2.0 ** (1.0 / 6.0)


def check(packing: str, dimension: int):
    """A clear error for a packing that is unknown or does not exist in this dimension."""
    if packing not in PACKINGS:
        raise ValueError(f"packing: {packing!r} is not one of {PACKINGS}")
    if packing in DIMENSION and DIMENSION[packing] != dimension:
        allowed = [p for p in PACKINGS if DIMENSION.get(p, dimension) == dimension]
        raise ValueError(f"packing: {packing!r} is {DIMENSION[packing]}D only; a {dimension}D scene is packed "
                         f"one of {allowed}")


def spacing(packing: str, l0: float) -> float:
    """The nearest-neighbour distance of the lattice (its pitch; l0 for the square one)."""
    return {"square": 1.0, "hexagonal": HEX_SPACING, "fcc": FCC_SPACING}[packing] * l0


def layer(packing: str, l0: float) -> float:
    """The distance between horizontal layers of a layered packing."""
    pitch = spacing(packing, l0)
    return 0.5 * np.sqrt(3.0) * pitch if packing == "hexagonal" else pitch / np.sqrt(2.0)


def vectors(packing: str, dimension: int, l0: float) -> np.ndarray:
    """Basis vectors (rows) of the lattice: l0 times the identity for the square one; for a
    layered one the horizontal pitch vectors and the vector to the next layer's nearest point."""
    check(packing, dimension)
    if packing == "square":
        return np.eye(dimension) * l0
    pitch = spacing(packing, l0)
    basis = np.eye(dimension) * pitch
    basis[-1, :-1] = 0.5 * pitch
    basis[-1, -1] = layer(packing, l0)
    return basis


def points(packing: str, lo, hi, l0: float, origin) -> np.ndarray:
    """Every point of the lattice anchored at `origin` that lies in the box [lo, hi]. Square:
    origin + (i + 1/2) l0 along every axis. Layered: layer k at origin_last + (k + 1/2) layer,
    its points at origin_h + (i + 1/4 + (k mod 2) / 2) pitch along each horizontal axis h."""
    lo, hi, origin = (np.asarray(v, float) for v in (lo, hi, origin))
    d = len(lo)
    check(packing, d)
    if packing == "square":
        idx = [np.arange(np.floor((lo[a] - origin[a]) / l0) - 1, np.ceil((hi[a] - origin[a]) / l0) + 1) for a in range(d)]
        grid = np.meshgrid(*idx, indexing="ij")
        p = np.stack([origin[a] + (g.ravel() + 0.5) * l0 for a, g in enumerate(grid)], axis=1)
    else:
        a, b = spacing(packing, l0), layer(packing, l0)
        k = np.arange(np.floor((lo[-1] - origin[-1]) / b) - 1, np.ceil((hi[-1] - origin[-1]) / b) + 1)
        cols = [np.arange(np.floor((lo[h] - origin[h]) / a) - 1, np.ceil((hi[h] - origin[h]) / a) + 1)
                for h in range(d - 1)]
        grid = np.meshgrid(k, *cols, indexing="ij")
        k = grid[0]
        axes = [origin[h] + (grid[h + 1] + 0.25 + 0.5 * (k % 2)) * a for h in range(d - 1)]
        axes.append(origin[-1] + (k + 0.5) * b)
        p = np.stack([x.ravel() for x in axes], axis=1)
    return p[np.all((p >= lo) & (p <= hi), axis=1)]


def clearance(packing: str, l0: float, dimension: int) -> np.ndarray:
    """How far a filled region's points keep from its faces, per axis: half a spacing (square),
    half a pitch horizontally and half a layer vertically (layered)."""
    if packing == "square":
        return np.full(dimension, 0.5 * l0)
    return np.array([0.5 * spacing(packing, l0)] * (dimension - 1) + [0.5 * layer(packing, l0)])


def site(packing: str, l0: float, origin, parity: int = 0) -> np.ndarray:
    """One point of the lattice anchored at `origin` in a layer of the given parity (layer 0 or 1;
    the square lattice has one kind of point)."""
    origin = np.asarray(origin, float)
    if packing == "square":
        return origin + 0.5 * l0
    a, b = spacing(packing, l0), layer(packing, l0)
    return np.array([*(origin[:-1] + (0.25 + 0.5 * parity) * a), origin[-1] + (parity + 0.5) * b])


def parity_period(packing: str, l0: float, dimension: int) -> np.ndarray:
    """Per axis, the period after which the lattice's points repeat with their layer parity: a
    pitch horizontally, two layers vertically (layered); l0 (square, one kind of point)."""
    if packing == "square":
        return np.full(dimension, float(l0))
    return np.array([spacing(packing, l0)] * (dimension - 1) + [2.0 * layer(packing, l0)])


def layered_points(packing: str, lo, hi, l0: float, origin, clear=None) -> np.ndarray:
    """Points of a layered packing (`points`) that sit in the box [lo, hi] `clear` away from
    its faces (per axis; default `clearance`: half a pitch of its sides and half a layer
    of its floor and top. A quarter pitch to a side wall, 0.77 l0 from its particles, made wall
    modes of period 2 in 2D at l0 = 0.02 m: docs/method-choices.md)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    d = len(lo)
    check(packing, d)
    half = (clearance(packing, l0, d) if clear is None else np.broadcast_to(np.asarray(clear, float), (d,))) \
        - 1e-9 * spacing(packing, l0)
    p = points(packing, lo - half, hi + half, l0, origin)
    return p[np.all((p - half >= lo) & (p + half <= hi), axis=1)]

