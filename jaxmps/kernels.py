"""MPS weight functions and the reference values computed from an ideal lattice.

The kernel of the paper (eq. 3) is finite at r = 0; the classic Koshizuka-Oka kernel
`re/r - 1` is offered for comparison. Reference values (`n0`, `lambda` of eq. 7 and the
flat-surface asymmetry `|F|0` of eq. 11) are computed once, per radius, on the same lattice
that the scene's fluid is built on: square/cubic of spacing l0, or hexagonal (2D) of the
scene's own spacing (`scene.Scene.spacing`).
"""
from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

KERNELS = ("improved", "classic")


def weight(r, re, kernel: str = "improved", xp=np):
    """Kernel W(r) for 0 <= r < re, zero beyond. `xp` is numpy or jax.numpy."""
    if kernel == "improved":  # eq. 3
        w = re / (0.85 * r + 0.15 * re) - 1.0
    elif kernel == "classic":  # Koshizuka & Oka (1996); only ever evaluated at r > 0
        w = re / xp.maximum(r, 1e-12 * re) - 1.0
    else:
        raise ValueError(f"kernel: {kernel!r} is not one of {KERNELS}")
    return xp.where(r < re, w, 0.0)


class ReferenceValues(NamedTuple):
    """Reference values of one kernel radius (all dimensionless except `lam`)."""

    radius: float  # re, in metres
    n0: float  # number density of a full interior neighbourhood
    lam: float  # eq. 7: sum r^2 W / sum W, in m^2
    surface_asymmetry: float  # |F|0 of eq. 11 for a flat free surface


def hexagonal_vectors(spacing: float) -> np.ndarray:
    """The two lattice vectors of the 2D hexagonal (triangular) lattice with nearest-neighbour
    distance `spacing`: rows along x, a row spacing of sqrt(3)/2 of it."""
    return np.array([[spacing, 0.0], [0.5 * spacing, 0.5 * np.sqrt(3.0) * spacing]])


def _lattice(dimension: int, re: float, l0: float, spacing: float | None = None) -> np.ndarray:
    if spacing is None:
        m = int(np.ceil(re / l0)) + 1
        pts = np.array(list(itertools.product(range(-m, m + 1), repeat=dimension)), float) * l0
    else:
        m = int(np.ceil(2 * re / spacing)) + 1
        pts = np.array(list(itertools.product(range(-m, m + 1), repeat=2)), float) @ hexagonal_vectors(spacing)
    r = np.linalg.norm(pts, axis=1)
    return pts[(r > 0) & (r < re)]


def reference_values(dimension: int, l0: float, re: float, kernel: str = "improved",
                     spacing: float | None = None) -> ReferenceValues:
    """n0, lambda and |F|0 for a particle of an ideal lattice: square/cubic of spacing l0, or
    (2D, `spacing` given) hexagonal of that nearest-neighbour distance."""
    if spacing is not None and dimension != 2:
        raise ValueError(f"reference_values: a hexagonal lattice is 2D only, not {dimension}D")
    pts = _lattice(dimension, re, l0, spacing)
    r = np.linalg.norm(pts, axis=1)
    w = weight(r, re, kernel)
    n0 = float(w.sum())
    lam = float((r**2 * w).sum() / w.sum())
    # |F|0: the particle sits on the top layer of a half-filled lattice (last axis <= 0).
    half = pts[:, -1] <= 1e-9 * l0
    f = dimension / n0 * ((-pts[half]) / r[half, None] * w[half, None]).sum(axis=0)
    return ReferenceValues(re, n0, lam, float(np.linalg.norm(f)))
