"""MPS weight functions and the reference values computed from an ideal lattice.

The kernel of the paper (eq. 3) is finite at r = 0; the classic Koshizuka-Oka kernel
`re/r - 1` is offered for comparison. Reference values (`n0`, `lambda` of eq. 7 and the
flat-surface asymmetry `|F|0` of eq. 11) are computed once, per radius, on the same lattice
that the scene's fluid is built on (`scene.Scene.packing`): square/cubic of spacing l0, or a
close packing (2D hexagonal, 3D face-centred cubic; lattice.py) of one particle per l0^D.
"""
from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

from . import lattice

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


def _lattice(dimension: int, re: float, l0: float, packing: str = "square") -> np.ndarray:
    basis = lattice.vectors(packing, dimension, l0)
    m = int(np.ceil(2 * re / lattice.spacing(packing, l0))) + 1
    pts = np.array(list(itertools.product(range(-m, m + 1), repeat=dimension)), float) @ basis
    r = np.linalg.norm(pts, axis=1)
    return pts[(r > 0) & (r < re)]


def reference_values(dimension: int, l0: float, re: float, kernel: str = "improved",
                     packing: str = "square") -> ReferenceValues:
    """n0, lambda and |F|0 for a particle of an ideal lattice (lattice.PACKINGS) of one particle
    per l0^D: square/cubic of spacing l0, hexagonal (2D) or face-centred cubic (3D)."""
    pts = _lattice(dimension, re, l0, packing)
    r = np.linalg.norm(pts, axis=1)
    w = weight(r, re, kernel)
    n0 = float(w.sum())
    lam = float((r**2 * w).sum() / w.sum())
    # |F|0: the particle sits on the top layer of a half-filled lattice (last axis <= 0).
    half = pts[:, -1] <= 1e-9 * l0
    f = dimension / n0 * ((-pts[half]) / r[half, None] * w[half, None]).sum(axis=0)
    return ReferenceValues(re, n0, lam, float(np.linalg.norm(f)))
