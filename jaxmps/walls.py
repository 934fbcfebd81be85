"""Walls as planes: what a tank's flat walls contribute to a fluid row, from its distances to them.

A wall-particle lattice is one way to give a row near a wall the neighbourhood it misses; it
is also most of a 3D scene's particles, and a lattice the fluid does not fit. Here the walls
are what they are, axis-aligned planes fixed in the tank frame, and the region beyond them is
the fluid's own lattice continued through the plane (aligned with the plane along its normal,
with the row along the plane). What that region adds to each sum the operators take, as a
function of the row's distances to the planes, is tabulated once per model (`tables`) and read
by multilinear interpolation (`wall_sums`): a row costs a few table reads per plane near it,
not a neighbourhood of wall particles. Edges and corners: the region beyond two or three
planes is their union, summed by inclusion and exclusion over the half-spaces and their
intersections (quadrants, octants), each with its own table. A row of the lattice at rest
next to a wall, an edge or a corner then has exactly the full lattice's number density n0.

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

from .kernels import weight

PACKINGS = ("square",)
# c of the divergence's wall velocity u*_i - c (u_i . n) n [choice: docs/method-choices.md, "Walls as
# planes"]: the mirror (2) made period-2 wall modes in 3D still water and lost the 2D dam break at
# its impact; at rest (1) still water was twice as loud; 1.5 keeps neither fault
NORMAL_REFLECTION = 1.5
# table spacing in l0 for regions beyond 1, 2, 3 planes: the lattice's rest distances (k + 1/2) l0
# are nodes of each, so the lattice at rest reads its sums exactly
SPACING = {1: 1 / 16, 2: 1 / 8, 3: 1 / 8}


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


@dataclasses.dataclass(frozen=True, eq=False)
class Planes:
    """A box's walls: per axis the low and high plane's coordinate, or None where there is no
    wall (an open top). Static: resolved at trace time."""

    lo: tuple
    hi: tuple
    # the viscous term's wall velocity: False the mirror image -u (no slip), True the mirror of
    # the normal part alone (slip)
    slip: bool = False

    @property
    def dimension(self) -> int:
        return len(self.lo)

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

    def distance(self, position, side, xp=jnp):
        """Distance of each position to one plane (positive inside)."""
        a, sign, c = side
        return sign * (c - position[..., a])


class Tables(NamedTuple):
    """Per region size k (1..D): the table (n,)*k + (Q,) over distances on a grid of `spacing`."""

    spacing: tuple  # (D,) m per node, region sizes 1..D
    values: tuple  # (D,) arrays


def _quantities(k: int, dimension: int) -> int:
    # Z, Zl, G (k), F (k), V (k), H block (k * k), H lateral (1)
    return 2 + 3 * k + k * k + 1


def check_packing(packing: str):
    """A clear error where the planes have no tables for the fluid's lattice."""
    if packing not in PACKINGS:
        raise ValueError(f"scene.walls: 'planes' needs the fluid on the square lattice (solver.method.packing = "
                         f"'square'), not {packing!r}; or keep scene.walls = 'particles' ('auto' picks)")


@functools.lru_cache(maxsize=16)
def tables(dimension: int, l0: float, re_density: float, re_laplacian: float, kernel: str,
           packing: str = "square") -> Tables:
    """The sums of the region beyond k planes (k = 1..D) for a row at distances d (nodes every
    SPACING[k] l0 up to the largest radius), over the lattice continued beyond them (numpy,
    float64, once per model)."""
    check_packing(packing)
    D = dimension
    reach = max(re_density, re_laplacian)
    m = int(np.ceil(reach / l0)) + 1
    spacings, values = [], []
    for k in range(1, D + 1):
        h = SPACING[k] * l0
        n = int(np.ceil(reach / h)) + 2
        grid = np.arange(n) * h
        d = np.stack(np.meshgrid(*[grid] * k, indexing="ij"), -1).reshape(-1, k)  # (G, k)
        normal = np.array(list(itertools.product(range(m), repeat=k)), float)  # (P1, k)
        combos = list(itertools.product(range(-m, m + 1), repeat=D - k))
        lateral = np.array(combos, float).reshape(len(combos), D - k)
        # r (G, P, D): outward along the normals, the row's own lattice along the rest
        rn = d[:, None, :] + (normal[None, :, :] + 0.5) * l0  # (G, P1, k)
        P1, P2 = normal.shape[0], lateral.shape[0]
        r = np.concatenate([np.repeat(rn[:, :, None, :], P2, axis=2),
                            np.broadcast_to(lateral[None, None] * l0, (d.shape[0], P1, P2, D - k))], axis=-1)
        r = r.reshape(d.shape[0], P1 * P2, D)
        dist = np.linalg.norm(r, axis=-1)
        w = weight(dist, re_density, kernel)
        wl = weight(dist, re_laplacian, kernel)
        inv2 = w / dist**2
        rk = r[..., :k]
        q = [w.sum(1), wl.sum(1)]
        q += list((rk * inv2[..., None]).sum(1).T)  # G
        q += list((rk * (w / dist)[..., None]).sum(1).T)  # F
        q += list((rk * wl[..., None]).sum(1).T)  # V
        block = np.einsum("gpa,gpb,gp->gab", rk, rk, inv2).reshape(d.shape[0], k * k)
        q += list(block.T)
        if D > k:
            q.append((r[..., k] ** 2 * inv2).sum(1))
        else:
            q.append(np.zeros(d.shape[0]))
        table = np.stack(q, -1).reshape(*([n] * k), _quantities(k, D))
        spacings.append(h)
        values.append(table)
    return Tables(tuple(spacings), tuple(values))


def _interpolate(table, spacing: float, d):
    """Multilinear interpolation of `table` ((n,)*k + (Q,)) at distances d (N, k); distances are
    clamped to the grid (beyond it every sum is zero)."""
    k = d.shape[1]
    n = table.shape[0]
    u = jnp.clip(d / spacing, 0.0, n - 1.000001)
    i0 = jnp.floor(u).astype(jnp.int32)
    t = u - i0
    flat = table.reshape(-1, table.shape[-1])
    strides = [n ** (k - 1 - a) for a in range(k)]
    out = 0.0
    for bits in itertools.product((0, 1), repeat=k):
        index = sum((i0[:, a] + b) * strides[a] for a, b in enumerate(bits))
        w = 1.0
        for a, b in enumerate(bits):
            w = w * (t[:, a] if b else 1.0 - t[:, a])
        out = out + w[:, None] * flat[index]
    return out


def wall_sums(position, planes: Planes, tabs: Tables, dtype=None) -> WallSums:
    """What the planes add to each row's sums at `position` (N, D): the regions beyond k planes
    (k = 1..D) read from their table at once, then each global component summed from the
    regions' local ones with the outward normals' signs and those of inclusion and exclusion over
    the half-spaces. (The maps are static: sums of slices, not scatters or small dots, which
    XLA's CPU runs several times slower.)"""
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
        d = jnp.stack([jnp.stack([side[1] * (side[2] - position[:, side[0]]) for side in region], axis=-1)
                       for region in regions])  # (R, N, k): distance to each plane, positive inside
        q = sign * _interpolate(jnp.asarray(tabs.values[k - 1], dtype), tabs.spacing[k - 1],
                                d.reshape(-1, k)).reshape(len(regions), N, -1)
        # read once: without the barrier XLA's CPU fuses the table reads into each of the many
        # slices below and repeats them (a 3D tank's sums took 20 times as long)
        q = lax.optimization_barrier(q)
        density.append(jnp.sum(q[..., 0], axis=0))
        laplacian.append(jnp.sum(q[..., 1], axis=0))
        for r, region in enumerate(regions):
            axes = [side[0] for side in region]
            for p, (a, normal, _) in enumerate(region):
                terms["gradient"][a].append(normal * q[r, :, 2 + p])
                terms["surface"][a].append(normal * q[r, :, 2 + k + p])
                terms["first"][a].append(normal * q[r, :, 2 + 2 * k + p])
                terms["normal_laplacian"][a].append(q[r, :, 1])
                for p2, (a2, normal2, _) in enumerate(region):
                    moment_terms[a][a2].append(normal * normal2 * q[r, :, 2 + 3 * k + p * k + p2])
            for t in range(D):
                if t not in axes:
                    moment_terms[t][t].append(q[r, :, -1])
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
