import numpy as np
import pytest

from jaxmps import scene as sc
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
