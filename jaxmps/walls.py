"""Walls as planes: what a tank's flat walls contribute to a fluid row, from its distances to them.

A wall-particle lattice is one way to give a row near a wall the neighbourhood it misses; it
is also most of a 3D scene's particles, and a lattice the fluid does not fit. Here the walls
are what they are, axis-aligned planes fixed in the tank frame, and the region beyond them is
the fluid's own lattice continued through the plane (anchored where the scene packed it along
the plane's normal, with the row along the plane). What that region adds to each sum the
operators take, as a function of the row's distances to the planes, is tabulated once per model
and wall geometry (`tables`) and read by multilinear interpolation (`wall_sums`): a row costs a
few table reads per plane near it, not a neighbourhood of wall particles. Edges and corners: the
region beyond two or three planes is their union, summed by inclusion and exclusion over the
half-spaces and their intersections (quadrants, octants), each with its own table. A close
packing's layers alternate, so its tables come in two, one per layer parity of the row, blended
by where the row sits. A row of the lattice at rest next to a wall, an edge or a corner then has
exactly the full lattice's number density n0, in every packing.

The values the region holds (docs/method-choices.md, "Walls as planes"):
- pressure: the row's own, extended hydrostatically, p_w = p_i + rho g_eff . (r_w - r_i)
  (the Neumann condition dp/dn = rho g_eff . n, gravity and the tank's acceleration);
- velocity, in the divergence: u_w = u*_i - c (u_i . n) n, the row's with its physical normal
  velocity taken back c = NORMAL_REFLECTION times (1: at rest along the normal, as a wall
  particle is; 2: the mirror image), so still water sources nothing and a row moving into the
  wall is compressed against it;
- velocity, in the viscous term: the mirror image, -u_i (no slip) or u_i less twice its normal
  part (slip).

The tables hold raw sums over the region's lattice points r = r_w - r_i, in a local frame whose
first k axes are the region's outward normals: Z = sum W (density radius), Zl = sum W
(Laplacian radius), G = sum r W / r^2, F = sum r W / |r|, H = sum r r^T W / r^2 (its block over
the normals, and the one value every lateral axis has on the diagonal), V = sum r Wl.
"""
from __future__ import annotations

import dataclasses
import functools
import itertools
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import lax

from . import lattice
from .kernels import weight

# c of the divergence's wall velocity u*_i - c (u_i . n) n [choice: docs/method-choices.md, "Walls as
# planes"]: the mirror (2) made period-2 wall modes in 3D still water and lost the 2D dam break at
# its impact; at rest (1) still water was twice as loud; 1.5 keeps neither fault
NORMAL_REFLECTION = 1.5
# table nodes per parity period (lattice.parity_period) of each region axis, for regions beyond
# 1, 2, 3 planes: the lattice's rest distances are nodes, so the lattice at rest reads its sums
# exactly
NODES_PER_PERIOD = {1: 16, 2: 8, 3: 8}


class WallSums(NamedTuple):
    """What the walls add to one row's sums, in the global frame (raw sums, no D / n0)."""

    density: jnp.ndarray  # (N,) sum W at the density radius
    laplacian: jnp.ndarray  # (N,) sum W at the Laplacian radius
    gradient: jnp.ndarray  # (N, D) sum r W / r^2 (density radius)
    surface: jnp.ndarray  # (N, D) sum r W / |r| (density radius)
    moment: jnp.ndarray  # (N, D, D) sum r r^T W / r^2 (density radius)
    first: jnp.ndarray  # (N, D) sum r W (Laplacian radius)
    # (N, D) the Laplacian-radius weight of the regions beyond a plane normal to each axis (with
    # inclusion-exclusion signs): the slip condition's per-axis share of `laplacian`
    normal_laplacian: jnp.ndarray


@dataclasses.dataclass(frozen=True)
class Planes:
    """A box's walls: per axis the low and high plane's coordinate, or None where there is no
    wall (an open top), and the fluid's lattice the region beyond them continues (its packing and
    the origin the scene anchored it at, `lattice.points`). Static: resolved at trace time."""

    lo: tuple
    hi: tuple
    # the viscous term's wall velocity: False the mirror image -u (no slip), True the mirror of
    # the normal part alone (slip)
    slip: bool = False
    packing: str = "square"
    origin: tuple | None = None  # None: the zero vector

    @property
    def dimension(self) -> int:
        return len(self.lo)

    @property
    def anchor(self) -> tuple:
        return tuple(self.origin) if self.origin is not None else (0.0,) * self.dimension

    def sides(self):
        """(axis, sign, coordinate) of every plane, sign the outward normal's along the axis."""
        out = []
        for a in range(self.dimension):
            if self.lo[a] is not None:
                out.append((a, -1, float(self.lo[a])))
            if self.hi[a] is not None:
                out.append((a, 1, float(self.hi[a])))
        return out

    def regions(self):
        """Every non-empty set of planes with at most one per axis (the half-spaces' intersections
        that are not empty), as tuples of (axis, sign, coordinate), axes increasing."""
        per_axis = []
        for a in range(self.dimension):
            choice = [None] + [s for s in self.sides() if s[0] == a]
            per_axis.append(choice)
        out = []
        for combo in itertools.product(*per_axis):
            chosen = tuple(c for c in combo if c is not None)
            if chosen:
                out.append(chosen)
        return out


class Tables(NamedTuple):
    """Per region size k (1..D), the regions of that size in `Planes.regions()` order, stacked:
    each region's table over the row's distances to its planes, nodes at origin + i spacing per
    axis, for each kind of lattice point the row may be (its layer parity), and where there are
    two kinds, what tells them apart along each region axis (the phase of a parity-0 point and
    the period)."""

    origin: tuple  # per k: (R, k) m, the first node's distance
    spacing: tuple  # per k: (R, k) m per node
    values: tuple  # per k: (R, P, n, ..., n, Q) raw sums; P = 1 (square) or 2 (layered)
    site: tuple  # per k: (R, k) m, the coordinate of a parity-0 point along each region axis
    period: tuple  # per k: (R, k) m, the parity period along each region axis


def _quantities(k: int, dimension: int) -> int:
    # Z, Zl, G (k), F (k), V (k), H block (k * k), H lateral diagonal (D - k)
    return 2 + 3 * k + k * k + (dimension - k)


def _region_table(region, parity, planes: Planes, l0, re_density, re_laplacian, kernel):
    """One region's table (numpy, float64): the sums over the fluid's lattice points beyond all
    of the region's planes, for a row at the nodes' distances from the planes and, along the other
    axes, on a point of the given parity (the row's own lattice there, so no lateral position
    matters)."""
    D, packing, origin = planes.dimension, planes.packing, planes.anchor
    k = len(region)
    reach = max(re_density, re_laplacian)
    period = lattice.parity_period(packing, l0, D)
    # a filled region on planes holds every lattice point inside it (scene.tank, scene.box): a
    # point is beyond a plane where it lies outside it by more than round-off
    edge = np.full(D, -1e-9 * lattice.spacing(packing, l0))
    row = lattice.site(packing, l0, origin, parity)
    point = lattice.site(packing, l0, origin, 0)
    grid_origin, spacing, site, periods, grids = [], [], [], [], []
    for a, sign, c in region:
        h = period[a] / NODES_PER_PERIOD[k]
        rest = sign * (c - point[a])  # a parity-0 point's distance: nodes on the lattice's
        o = rest % h - h
        n = int(np.ceil((reach - o) / h)) + 2  # beyond that the region is out of reach
        grid_origin.append(o), spacing.append(h), site.append(point[a]), periods.append(period[a])
        grids.append((o, h, n))
    n = max(g[2] for g in grids)
    grids = [o + np.arange(n) * h for o, h, _ in grids]
    # the lattice points beyond every plane of the region that a node can reach
    lo, hi = row - reach - period, row + reach + period
    for p, (a, sign, c) in enumerate(region):
        ends = (c - sign * edge[a], c + sign * (reach + spacing[p]))
        lo[a], hi[a] = min(ends), max(ends)
    pts = lattice.points(packing, lo, hi, l0, origin)
    beyond = np.ones(len(pts), bool)
    for a, sign, c in region:
        beyond &= sign * (c - pts[:, a]) < edge[a]
    pts = pts[beyond]
    axes = [a for a, _, _ in region]
    signs = np.array([s for _, s, _ in region], float)
    lateral = [t for t in range(D) if t not in axes]
    d = np.stack(np.meshgrid(*grids, indexing="ij"), -1).reshape(-1, k)  # (G, k)
    q = []
    for chunk in np.array_split(np.arange(len(d)), max(1, len(d) * len(pts) // 2_000_000)):
        rows = np.broadcast_to(row, (len(chunk), D)).copy()
        for p, (a, sign, c) in enumerate(region):
            rows[:, a] = c - sign * d[chunk, p]
        r = pts[None] - rows[:, None]  # (G, P, D)
        dist = np.maximum(np.linalg.norm(r, axis=-1), 1e-30)
        w = weight(dist, re_density, kernel)
        wl = weight(dist, re_laplacian, kernel)
        inv2 = w / dist ** 2
        rk = r[..., axes] * signs  # local frame: along the outward normals
        part = [w.sum(1), wl.sum(1)]
        part += list((rk * inv2[..., None]).sum(1).T)  # G
        part += list((rk * (w / dist)[..., None]).sum(1).T)  # F
        part += list((rk * wl[..., None]).sum(1).T)  # V
        part += list(np.einsum("gpa,gpb,gp->gab", rk, rk, inv2).reshape(len(chunk), k * k).T)
        part += [(r[..., t] ** 2 * inv2).sum(1) for t in lateral]
        q.append(np.stack(part, -1))
    q = np.concatenate(q)
    table = q.reshape(*([n] * k), _quantities(k, D))
    if np.abs(table[(-1,) * k]).max() > 0:  # the last node must be out of reach
        raise AssertionError("walls: a table's grid does not reach past the kernel")
    return table, grid_origin, spacing, site, periods


@functools.lru_cache(maxsize=16)
def tables(planes: Planes, l0: float, re_density: float, re_laplacian: float, kernel: str) -> Tables:
    """Every region's sums (`_region_table`), per region size stacked (numpy, float64, once per
    model and wall geometry)."""
    lattice.check(planes.packing, planes.dimension)
    parities = (0,) if planes.packing == "square" else (0, 1)
    out = {name: [] for name in Tables._fields}
    for k in range(1, planes.dimension + 1):
        regions = [r for r in planes.regions() if len(r) == k]
        parts = {name: [] for name in Tables._fields}
        for region in regions:
            per = [_region_table(region, p, planes, l0, re_density, re_laplacian, kernel) for p in parities]
            n = max(t[0].shape[0] for t in per)
            parts["values"].append(np.stack([_pad(t[0], n) for t in per]))
            for name, i in (("origin", 1), ("spacing", 2), ("site", 3), ("period", 4)):
                parts[name].append(np.array(per[0][i]))
        if regions:
            n = max(v.shape[1] for v in parts["values"])
            parts["values"] = [_pad(v, n, skip=1) for v in parts["values"]]
            for name in Tables._fields:
                out[name].append(np.stack(parts[name]))
        else:
            for name in Tables._fields:
                out[name].append(None)
    return Tables(*(tuple(out[name]) for name in Tables._fields))


def _pad(table, n, skip=0):
    """`table` extended with zero nodes to n per grid axis (the sums beyond reach are zero)."""
    k = table.ndim - 1 - skip
    pad = [(0, 0)] * skip + [(0, n - table.shape[skip + a]) for a in range(k)] + [(0, 0)]
    return np.pad(table, pad)


def _interpolate(values, origin, spacing, d):
    """Multilinear interpolation of each region's table (values (R, P, n, ..., n, Q)) at the
    rows' distances d (R, N, k): (P, R, N, Q). Distances are clamped to the grid (beyond it
    every sum is zero)."""
    R, P = values.shape[:2]
    k = d.shape[-1]
    n = values.shape[2]
    u = jnp.clip((d - origin[:, None, :]) / spacing[:, None, :], 0.0, n - 1.000001)
    i0 = jnp.floor(u).astype(jnp.int32)
    t = u - i0
    flat = values.reshape(R * P * n ** k, values.shape[-1])
    strides = [n ** (k - 1 - a) for a in range(k)]
    base = (jnp.arange(R) * P * n ** k)[:, None]
    out = [0.0] * P
    for bits in itertools.product((0, 1), repeat=k):
        index = base + sum((i0[..., a] + b) * strides[a] for a, b in enumerate(bits))
        w = 1.0
        for a, b in enumerate(bits):
            w = w * (t[..., a] if b else 1.0 - t[..., a])
        for p in range(P):
            out[p] = out[p] + w[..., None] * flat[index + p * n ** k]
    return out


def wall_sums(position, planes: Planes, tabs: Tables, dtype=None) -> WallSums:
    """What the planes add to each row's sums at `position` (N, D): the regions beyond k planes
    (k = 1..D) read from their tables at once (on a layered lattice the two layer parities'
    tables blended by where the row sits in the parity period along the region's axes: at rest
    a row reads its own parity's), then each global component summed from the regions' local
    ones with the outward normals' signs and those of inclusion and exclusion over the
    half-spaces. (The maps are static: sums of slices, not scatters or small dots, which XLA's
    CPU runs several times slower.)"""
    N, D = position.shape
    dtype = position.dtype if dtype is None else dtype
    terms = {name: [[] for _ in range(D)] for name in ("gradient", "surface", "first", "normal_laplacian")}
    moment_terms = [[[] for _ in range(D)] for _ in range(D)]
    density, laplacian = [], []
    for k in range(1, D + 1):
        regions = [r for r in planes.regions() if len(r) == k]
        if not regions:
            continue
        sign = 1.0 if k % 2 else -1.0
        const = lambda name: jnp.asarray(getattr(tabs, name)[k - 1], dtype)
        d = jnp.stack([jnp.stack([side[1] * (side[2] - position[:, side[0]]) for side in region], axis=-1)
                       for region in regions])  # (R, N, k): distance to each plane, positive inside
        parts = _interpolate(const("values"), const("origin"), const("spacing"), d)
        if len(parts) == 1:
            q = parts[0]
        else:
            x = jnp.stack([position[:, [side[0] for side in region]] for region in regions])  # (R, N, k)
            phase = 2.0 * jnp.pi * (x - const("site")[:, None, :]) / const("period")[:, None, :]
            w0 = jnp.mean(0.5 + 0.5 * jnp.cos(phase), axis=-1, keepdims=True)  # 1 on a parity-0 point
            q = w0 * parts[0] + (1.0 - w0) * parts[1]
        q = sign * q
        # read once: without the barrier XLA's CPU fuses the table reads into each of the many
        # slices below and repeats them (a 3D tank's sums took 20 times as long)
        q = lax.optimization_barrier(q)
        density.append(jnp.sum(q[..., 0], axis=0))
        laplacian.append(jnp.sum(q[..., 1], axis=0))
        for r, region in enumerate(regions):
            axes = [side[0] for side in region]
            lateral = [t for t in range(D) if t not in axes]
            for p, (a, normal, _) in enumerate(region):
                terms["gradient"][a].append(normal * q[r, :, 2 + p])
                terms["surface"][a].append(normal * q[r, :, 2 + k + p])
                terms["first"][a].append(normal * q[r, :, 2 + 2 * k + p])
                terms["normal_laplacian"][a].append(q[r, :, 1])
                for p2, (a2, normal2, _) in enumerate(region):
                    moment_terms[a][a2].append(normal * normal2 * q[r, :, 2 + 3 * k + p * k + p2])
            for i, t in enumerate(lateral):
                moment_terms[t][t].append(q[r, :, 2 + 3 * k + k * k + i])
    zero = jnp.zeros(N, dtype)
    total = lambda parts: sum(parts[1:], parts[0]) if parts else zero
    columns = {name: jnp.stack([total(c) for c in cols], axis=-1) for name, cols in terms.items()}
    moment = jnp.stack([jnp.stack([total(c) for c in row], axis=-1) for row in moment_terms], axis=-2)
    return WallSums(total(density), total(laplacian), columns["gradient"], columns["surface"], moment,
                    columns["first"], columns["normal_laplacian"])


def keep_inside(position, velocity, planes: Planes, margin: float):
    """Positions held at least `margin` inside every plane, and the normal velocity of a held
    particle that points out of the wall removed: no particle crosses a wall, whatever a step
    asked of it (a safeguard; the walls' pressure keeps the fluid off them in a run)."""
    for a, sign, c in planes.sides():
        limit = c - sign * margin
        beyond = sign * (position[:, a] - limit) > 0
        position = position.at[:, a].set(jnp.where(beyond, limit, position[:, a]))
        outward = beyond & (sign * velocity[:, a] > 0)
        velocity = velocity.at[:, a].set(jnp.where(outward, 0.0, velocity[:, a]))
    return position, velocity
