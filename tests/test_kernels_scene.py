import numpy as np
import pytest

from jaxmps import lattice, scene as sc
from jaxmps.kernels import reference_values, weight


def test_kernel_eq3_finite_at_zero_and_zero_at_re():
    re = 2.1
    assert weight(np.array(0.0), re) == pytest.approx(1 / 0.15 - 1)
    assert weight(np.array(re), re) == 0.0
    assert weight(np.array(re - 1e-9), re) == pytest.approx(0.0, abs=1e-8)
    assert weight(np.array(1.0), re, "classic") == pytest.approx(1.1)


@pytest.mark.parametrize("dimension", [2, 3])
def test_reference_values_by_hand(dimension):
    # re = 2.1 l0 holds the neighbours at distance 1, sqrt2 (and sqrt3 in 3D) and 2 on the lattice
    l0, re = 0.01, 0.021
    ref = reference_values(dimension, l0, re)
    w = lambda r: re / (0.85 * r + 0.15 * re) - 1
    shells = {2: [(4, l0), (4, np.sqrt(2) * l0), (4, 2 * l0)],
              3: [(6, l0), (12, np.sqrt(2) * l0), (8, np.sqrt(3) * l0), (6, 2 * l0)]}[dimension]
    n0 = sum(c * w(r) for c, r in shells)
    lam = sum(c * r * r * w(r) for c, r in shells) / n0
    assert ref.n0 == pytest.approx(n0, rel=1e-12)
    assert ref.lam == pytest.approx(lam, rel=1e-12)
    assert ref.surface_asymmetry > 0


@pytest.mark.parametrize("dimension", [2, 3])
def test_tank_layers_and_counts(dimension):
    l0 = 0.02
    size = (0.2, 0.1) if dimension == 2 else (0.2, 0.12, 0.1)
    s = sc.tank(size, 0.06, l0)
    nx = [round(v / l0) for v in size]
    assert s.count(sc.FLUID) == int(np.prod(nx[:-1])) * 3
    # one wall layer and two ghost layers on bottom and sides, none above the open top
    f = s.position[s.kind == sc.FLUID]
    assert f.min() > 0 and (f[:, :-1].max(axis=0) < np.array(size[:-1])).all()
    for kind, layer in ((sc.WALL, 1), (sc.GHOST, 3)):
        p = s.position[s.kind == kind]
        assert p[:, -1].min() == pytest.approx(-(layer - 0.5) * l0)
        assert p[:, -1].max() < size[-1]
    # every ghost takes its pressure from a wall particle next to it
    g = np.nonzero(s.kind == sc.GHOST)[0]
    src = s.ghost_source[g]
    assert (s.kind[src] == sc.WALL).all()
    d = np.linalg.norm(s.position[g] - s.position[src], axis=1)
    assert d.max() <= np.sqrt(dimension) * 2 * l0 + 1e-12
    # order: fluid, wall, ghost
    assert (np.diff(s.kind) >= 0).all()


def test_box_is_closed_and_drop_has_no_walls():
    s = sc.box((0.4, 0.2), [((0, 0), (0.1, 0.1))], 0.02)
    assert s.count(sc.FLUID) == 25
    assert s.position[s.kind == sc.WALL][:, 1].max() == pytest.approx(0.21)
    d = sc.free_body(lambda x: np.linalg.norm(x, axis=1) < 0.05, ((-0.05,) * 3, (0.05,) * 3), 0.01)
    assert d.count(sc.WALL) == 0 and d.count(sc.GHOST) == 0 and d.dimension == 3


def test_bad_scene_input_names_the_field():
    with pytest.raises(ValueError, match="depth"):
        sc.tank((1.0, 0.4), 0.5, 0.02)
    with pytest.raises(ValueError, match="size"):
        sc.tank((1.0, 0.41), 0.2, 0.02)
    with pytest.raises(ValueError, match=r"blocks\[0\]"):
        sc.box((0.4, 0.2), [((0, 0), (0.5, 0.1))], 0.02)


def test_hexagonal_reference_values_by_hand():
    # nearest-neighbour distance a = 1.0746 l0 (one particle per l0^2): within re = 2.1 l0 lie
    # the shells of 6 at a and 6 at sqrt(3) a = 1.861 l0; the shell at 2a = 2.149 l0 is outside
    l0, re = 0.01, 0.021
    a = lattice.HEX_SPACING * l0
    assert a == pytest.approx(1.0746 * l0, rel=1e-4) and a * a * np.sqrt(3) / 2 == pytest.approx(l0 * l0)
    ref = reference_values(2, l0, re, packing="hexagonal")
    w = lambda r: re / (0.85 * r + 0.15 * re) - 1
    n0 = 6 * w(a) + 6 * w(np.sqrt(3) * a)
    assert ref.n0 == pytest.approx(n0, rel=1e-12)
    assert ref.lam == pytest.approx((6 * a * a * w(a) + 18 * a * a * w(np.sqrt(3) * a)) / n0, rel=1e-12)
    with pytest.raises(ValueError, match="2D only"):
        reference_values(3, l0, re, packing="hexagonal")


@pytest.mark.parametrize("l0", [0.04, 0.02, 0.01])
def test_hexagonal_tank(l0):
    width = 1.0
    s = sc.tank((width, 0.4), 0.2, l0, packing="hexagonal")
    a = s.spacing
    f = s.position[: s.n_fluid]
    b = a * np.sqrt(3) / 2
    # whole rows within half a row of the depth, half a row spacing above the floor; the still
    # level is the fluid's volume (one particle per l0^2) over the floor, a few per cent below
    # the rows' top (half a spacing clear of each side wall)
    rows = round(0.2 / b)
    assert f[:, 1].min() == pytest.approx(b / 2) and f[:, 1].max() == pytest.approx((rows - 0.5) * b)
    assert abs(rows * b - 0.2) <= b / 2 + 1e-12
    assert s.still_level == pytest.approx(s.n_fluid * l0**2 / width, rel=1e-12)
    assert 0 < rows * b - s.still_level < 0.05 * s.still_level
    assert sc.tank((width, 0.4), 0.2, l0).still_level == pytest.approx(0.2, rel=1e-14)
    # every neighbour at the lattice distance, none nearer; half a spacing clear of the side walls
    d = np.linalg.norm(f[:, None] - f[None], axis=-1) + np.eye(len(f))
    assert d.min() == pytest.approx(a)
    assert f[:, 0].min() >= a / 2 - 1e-12 and f[:, 0].max() <= 1.0 - a / 2 + 1e-12
    # mirror-symmetric about the tank's middle, as the square lattice is
    mirrored = np.sort(np.round((1.0 - f[:, 0]) / l0, 6) + 1e3 * np.round(f[:, 1] / l0, 6))
    assert np.array_equal(mirrored, np.sort(np.round(f[:, 0] / l0, 6) + 1e3 * np.round(f[:, 1] / l0, 6)))
    assert (np.diff(s.kind) >= 0).all() and (s.kind[s.ghost_source[s.ghost_source >= 0]] == sc.WALL).all()


def test_hexagonal_box_drop_and_errors():
    s = sc.box((0.4, 0.2), [((0, 0), (0.1, 0.1)), ((0.05, 0), (0.15, 0.1))], 0.01, packing="hexagonal")
    f = s.position[: s.n_fluid]
    d = np.linalg.norm(f[:, None] - f[None], axis=-1) + np.eye(len(f))
    assert d.min() == pytest.approx(s.spacing)  # overlapping blocks: each lattice point once
    drop = sc.free_body(lambda x: np.linalg.norm(x, axis=1) < 0.05, ((-0.05,) * 2, (0.05,) * 2), 0.005,
                        packing="hexagonal")
    p = drop.position
    assert np.abs(p.mean(axis=0)).max() < 1e-12  # symmetric about both axes through the centre
    assert len(p) == pytest.approx(np.pi * 0.05**2 / 0.005**2, rel=0.05)
    with pytest.raises(ValueError, match="2D only"):
        sc.tank((0.2, 0.2, 0.2), 0.1, 0.02, packing="hexagonal")
    with pytest.raises(ValueError, match="packing: 'cubic' is not one of"):
        sc.tank((0.2, 0.2), 0.1, 0.02, packing="cubic")
    with pytest.raises(ValueError, match="'fcc' is 3D only"):
        sc.tank((0.2, 0.2), 0.1, 0.02, packing="fcc")


def test_fcc_reference_values_by_hand():
    # nearest-neighbour distance d = 2^(1/6) l0 (one particle per l0^3): within re = 2.1 l0 lie
    # the shells of 12 at d = 1.1225 l0, 6 at sqrt(2) d = 1.587 l0 and 24 at sqrt(3) d = 1.944 l0;
    # the shell of 12 at 2d = 2.245 l0 is outside
    l0, re = 0.01, 0.021
    d = lattice.FCC_SPACING * l0
    assert d**3 / np.sqrt(2) == pytest.approx(l0**3)
    ref = reference_values(3, l0, re, packing="fcc")
    w = lambda r: re / (0.85 * r + 0.15 * re) - 1
    shells = [(12, d), (6, np.sqrt(2) * d), (24, np.sqrt(3) * d)]
    n0 = sum(c * w(r) for c, r in shells)
    assert ref.n0 == pytest.approx(n0, rel=1e-12)
    assert ref.lam == pytest.approx(sum(c * r * r * w(r) for c, r in shells) / n0, rel=1e-12)
    with pytest.raises(ValueError, match="3D only"):
        reference_values(2, l0, re, packing="fcc")


@pytest.mark.parametrize("l0", [0.02, 0.01])
def test_fcc_tank(l0):
    s = sc.tank((0.2, 0.2, 0.2), 0.1, l0, packing="fcc")
    f = s.position[: s.n_fluid]
    d, c = s.spacing, lattice.layer("fcc", l0)
    assert c == pytest.approx(2 ** (-1 / 3) * l0)
    # whole layers within half a layer of the depth, half a layer above the floor; the still level
    # is the fluid's volume (one particle per l0^3) over the floor
    layers = round(0.1 / c)
    assert f[:, 2].min() == pytest.approx(c / 2) and f[:, 2].max() == pytest.approx((layers - 0.5) * c)
    assert len(np.unique(np.round(f[:, 2] / l0, 6))) == layers
    assert s.still_level == pytest.approx(s.n_fluid * l0**3 / 0.04, rel=1e-12)
    # twelve nearest neighbours at d for a particle away from the walls and the surface, none nearer
    r = np.linalg.norm(f[:, None] - f[None], axis=-1) + np.eye(len(f))
    assert r.min() == pytest.approx(d)
    inner = np.all((f[:, :2] > 0.1 - 2 * d) & (f[:, :2] < 0.1 + 2 * d), axis=1) & (f[:, 2] > 2 * c) & (f[:, 2] < 0.1 - 2 * c)
    assert inner.any() and (np.isclose(r[inner], d).sum(axis=1) == 12).all()
    # half a pitch clear of the side walls, mirror-symmetric about the tank's middle in x and y
    assert f[:, :2].min() >= d / 2 - 1e-12 and f[:, :2].max() <= 0.2 - d / 2 + 1e-12
    key = lambda p: np.sort(np.round(p / l0, 6) @ np.array([1e6, 1e3, 1.0]))
    for axis in (0, 1):
        m = f.copy()
        m[:, axis] = 0.2 - m[:, axis]
        assert np.array_equal(key(m), key(f))
    drop = sc.free_body(lambda x: np.linalg.norm(x, axis=1) < 0.05, ((-0.05,) * 3, (0.05,) * 3), 0.01, packing="fcc")
    assert np.abs(drop.position.mean(axis=0)).max() < 1e-12  # symmetric about the centre
    assert len(drop.position) == pytest.approx(4 / 3 * np.pi * 0.05**3 / 0.01**3, rel=0.1)


@pytest.mark.parametrize("name", ["drop-coarse-2d", "drop-2d"])
def test_a_deformed_drop_keeps_its_centre_particle(name):
    # the hexagonal lattice has a point at the drop's centre, where the mode-2 shape of the
    # deformed outline has no angle; it belongs to the drop (a NaN there once left a hole)
    from jaxmps import cases
    s = cases.get(name).build_scene()
    f = s.position[: s.n_fluid]
    assert np.linalg.norm(f - f.mean(axis=0), axis=1).min() < 1e-9 * s.l0
    assert np.isfinite(f).all()
