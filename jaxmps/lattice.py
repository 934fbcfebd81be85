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


def layered_points(packing: str, lo, hi, l0: float, origin) -> np.ndarray:
    """Points of a layered packing that sit in the box [lo, hi] with half a pitch clear of its
    sides and half a layer of its floor and top. Layer k lies at origin_last + (k + 1/2) layer;
    its points at origin_h + (i + 1/4 + (k mod 2) / 2) pitch along each horizontal axis h.
    (A quarter pitch to a side wall, 0.77 l0 from its particles, made wall modes of period 2 in
    2D at l0 = 0.02 m: docs/method-choices.md.)"""
    lo, hi, origin = (np.asarray(v, float) for v in (lo, hi, origin))
    d = len(lo)
    check(packing, d)
    a, b = spacing(packing, l0), layer(packing, l0)
    k = np.arange(np.floor((lo[-1] - origin[-1]) / b) - 1, np.ceil((hi[-1] - origin[-1]) / b) + 1)
    cols = [np.arange(np.floor((lo[h] - origin[h]) / a) - 1, np.ceil((hi[h] - origin[h]) / a) + 1)
            for h in range(d - 1)]
    grid = np.meshgrid(k, *cols, indexing="ij")
    k = grid[0]
    axes = [origin[h] + (grid[h + 1] + 0.25 + 0.5 * (k % 2)) * a for h in range(d - 1)]
    axes.append(origin[-1] + (k + 0.5) * b)
    p = np.stack([x.ravel() for x in axes], axis=1)
    half = np.array([0.5 * a] * (d - 1) + [0.5 * b]) - 1e-9 * a
    return p[np.all((p - half >= lo) & (p + half <= hi), axis=1)]
