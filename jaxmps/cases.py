"""The shipped cases (`jaxmps cases`): still water, free decay, dam break, parametric resonance,
drops, and the paper's Faraday cases in 2D and 3D. `get(name)` returns one; `Case` and its
sections (`case.py`) are named here too, so a user finds them beside the cases.
"""
from __future__ import annotations

import dataclasses
import difflib

from . import theory
from .case import Case, OutputSpec, ProbeSpec, SceneSpec, TimeSpec, expected_speed
from .config import Solver
from .params import Fluid, MotionSpec

__all__ = ["CASES", "get", "Case", "SceneSpec", "TimeSpec", "ProbeSpec", "OutputSpec", "MotionSpec", "Fluid",
           "expected_speed"]


def _still_water_2d():
    # settled 1 s: the lattice is not the discrete equations' rest state, and the stable step,
    # neutral about rest, keeps what the lattice start excites
    return Case("still-water-2d", "2D tank at rest: hydrostatic pressure, no spurious flow",
                SceneSpec("tank", 2, (1.0, 0.4), 0.2, 0.02), time=TimeSpec(2e-3, 5.0, 100, settle=1.0),
                probes=(ProbeSpec("bottom-centre", "pressure", (0.5, -0.01)),
                        ProbeSpec("centre", "wave", (0.5,)), ProbeSpec("centre-column", "wave-column", (0.5,))))


def _still_water_3d():
    return Case("still-water-3d", "small 3D tank at rest",
                SceneSpec("tank", 3, (0.2, 0.2, 0.2), 0.1, 0.02), time=TimeSpec(2e-3, 1.0, 50, settle=1.0),
                probes=(ProbeSpec("bottom-centre", "pressure", (0.1, 0.1, -0.01)),
                        ProbeSpec("centre", "wave", (0.1, 0.1))))


def _dam_break_2d():
    return Case("dam-break-2d", "water column 0.25 m x 0.5 m collapsing in a closed 1.0 m x 0.6 m box "
                "(Martin & Moyce / Koshizuka & Oka geometry)",
                SceneSpec("box", 2, (1.0, 0.6), l0=0.01, blocks=(((0.0, 0.0), (0.25, 0.5)),)),
                time=TimeSpec(2.5e-4, 1.0, 200),
                # on the wall surface x = 1.0 (not the l0 = 0.01 m wall layer at 1.005 m), so the probe
                # finds its wall particles at every resolution (it lost them at l0 = 0.005 m)
                probes=(ProbeSpec("right-wall-pressure", "pressure", (1.0, 0.05)),))


def _dam_break_3d():
    # the 2D case's column extruded across a 0.1 m wide box, at a CPU's l0 = 0.02 m (dt scaled with l0)
    return Case("dam-break-3d", "water column 0.25 m x 0.1 m x 0.5 m collapsing in a closed 1.0 m x 0.1 m x 0.6 m box "
                "(the 2D dam break extruded across the box)",
                SceneSpec("box", 3, (1.0, 0.1, 0.6), l0=0.02, blocks=(((0.0, 0.0, 0.0), (0.25, 0.1, 0.5)),)),
                time=TimeSpec(5e-4, 1.0, 100),
                probes=(ProbeSpec("right-wall-pressure", "pressure", (1.0, 0.05, 0.05)),))


# The paper's tank: B x L = 1 m x 1 m, h = 0.2 m (the paper's section 2). 2D cases are its x-z slice.
B, H_STILL = 1.0, 0.2
_G = theory.G
_W1 = theory.omega_n(1, B, H_STILL)  # 4.143 rad/s
_W2 = theory.omega_n(2, B, H_STILL)  # 7.239 rad/s


def _tank_case(name, description, dimension, l0, dt, t_end, motion=MotionSpec(), mode=0, amplitude=0.0,
               height=0.6, chunk=100, settle=2.0):
    size = (B, height) if dimension == 2 else (B, B, height)
    centre = (B / 2,) if dimension == 2 else (B / 2, B / 2)
    wall_pt = (0.0, 0.01) if dimension == 2 else (0.0, B / 2, 0.01)  # on the x = 0 wall, 1 cm up
    side = (0.1 * B,) if dimension == 2 else (0.1 * B, B / 2)
    probes = (ProbeSpec("probe-1", "wave", centre), ProbeSpec("probe-1-column", "wave-column", centre),
              ProbeSpec("side", "wave", side), ProbeSpec("side-column", "wave-column", side),
              ProbeSpec("wall-max", "wall-max"), ProbeSpec("wall-pressure", "pressure", wall_pt))
    return Case(name, description, SceneSpec("tank", dimension, size, H_STILL, l0, initial_mode=mode,
                                             initial_amplitude=amplitude),
                time=TimeSpec(dt, t_end, chunk, settle=settle), probes=probes, motion=motion)


def _faraday(name, description, omega_v, a_v, t_end, sway=True):
    sw = dict(sway_amplitude=0.0002, sway_omega=_W1, sway_duration=2.0) if sway else {}
    m = MotionSpec(heave_amplitude=a_v, heave_omega=omega_v, **sw)
    return (_tank_case(f"{name}-2d", description + " (2D slice, CPU-sized l0 = 0.02 m)", 2, 0.02, 2e-3, t_end, m),
            _tank_case(f"{name}-3d", description + " (3D at the paper's l0 = 0.01 m, dt = 1e-3 s)", 3, 0.01,
                       1e-3, t_end, m))


_PAPER = (
    *_faraday("faraday-validation-mushroom", "omega_v = 3.4 omega_1, kappa_v = 0.4 (paper Fig. 3)",
              3.4 * _W1, 0.4 * _G / (3.4 * _W1) ** 2, 20.0),
    *_faraday("faraday-validation-probe", "omega_v = 2 omega_1, a_v = 0.02 m (paper Fig. 4)", 2 * _W1, 0.02, 30.0),
    *_faraday("faraday-amplitude-small", "omega_v = 2 omega_2, a_v = 0.0045 m, kappa_v = 0.096 (paper Fig. 5a)",
              2 * _W2, 0.0045, 30.0),
    *_faraday("faraday-amplitude-large", "omega_v = 2 omega_2, a_v = 0.025 m, kappa_v = 0.534 (paper Figs. 5b, 6)",
              2 * _W2, 0.025, 30.0),
)
def _slab():
    """The Fig. 4 case in a CPU's reach: the 2D case's 1 m tank extruded across a 0.2 m slab at the
    2D case's l0 = 0.02 m (5,000 particles on walls as planes), the probes on the mid-plane. Two
    trades of accuracy for speed, measured side by side with the paper's settings
    (benchmarks/results/faraday_3d_slab.md): the Laplacian at 3.1 l0 instead of 4.01 l0 (in 3D its
    pairs are most of the step's work: 172 slots a row instead of 342) and dt = 2.5e-3 s (Courant
    0.196 at the expected speed)."""
    full = _tank_case("faraday-validation-probe-slab-3d", "omega_v = 2 omega_1, a_v = 0.02 m (paper Fig. 4) in a "
                      "1 m x 0.2 m slab of the tank (CPU-sized 3D: l0 = 0.02 m, dt = 2.5e-3 s, Laplacian radius "
                      "3.1 l0)", 3, 0.02, 2.5e-3, 30.0,
                      MotionSpec(heave_amplitude=0.02, heave_omega=2 * _W1, sway_amplitude=0.0002, sway_omega=_W1,
                                 sway_duration=2.0))
    full = dataclasses.replace(full, solver=Solver().replace(re_laplacian=3.1))
    mid = 0.1
    probes = tuple(ProbeSpec(p.name, p.kind, () if not p.position else (p.position[0], mid, *p.position[2:]))
                   for p in full.probes)
    return dataclasses.replace(full, scene=dataclasses.replace(full.scene, tank=(B, 2 * mid, 0.6)), probes=probes)


_VALIDATION = (
    _tank_case("free-decay-2d", "linear sloshing: mode-1 surface of 5 mm released in the 2D tank", 2, 0.02, 2e-3,
               6.0, mode=1, amplitude=0.005, height=0.4),
    _tank_case("free-decay-3d", "linear sloshing in 3D: mode-(1,0) surface of 5 mm released in the paper's 1 m x 1 m "
               "tank (CPU-sized l0 = 0.04 m)", 3, 0.04, 4e-3, 6.0, mode=1, amplitude=0.005, height=0.4),
    _tank_case("parametric-2d", "parametric resonance: mode-1 surface of 3 mm, heave at 2 omega_1, kappa_v = 0.4",
               2, 0.02, 2e-3, 10.0, MotionSpec(heave_amplitude=0.4 * _G / (2 * _W1) ** 2, heave_omega=2 * _W1),
               mode=1, amplitude=0.003),
)

def _drops():
    """Water drops without gravity or walls (surface tension): R = 1 cm, l0 = R / 10.
    Laplace pressure sigma / R (2D), 2 sigma / R (3D); mode-2 frequency
    omega^2 = (n^3 - n) sigma / (rho R^3) in 2D, (n - 1) n (n + 2) sigma / (rho R^3) in 3D."""
    fluid = Fluid(surface_tension=0.0728)
    out = []
    for d, l0 in ((2, 0.001), (3, 0.002)):
        out.append(Case(f"drop-{d}d", f"{d}D water drop, R = 1 cm, 5% mode-2 deformation, oscillating under surface "
                        "tension (no gravity, no walls)",
                        SceneSpec("drop", d, tuple([0.02] * d), 0.01, l0, radius=0.01, deformation=0.05),
                        fluid=fluid, gravity=0.0, time=TimeSpec(2.5e-4 * l0 / 0.001, 1.0, 100),
                        probes=(ProbeSpec("centre-pressure", "fluid-pressure", tuple([0.0] * d)),)))
        out.append(Case(f"drop-square-{d}d", f"{d}D square drop of half-width 1 cm relaxing to a circle (viscous: "
                        "nu = 1e-4 m^2/s, so it settles within about a second)",
                        SceneSpec("drop", d, tuple([0.02] * d), 0.01, l0, radius=0.01, shape="square"),
                        fluid=Fluid(viscosity=1e-4, surface_tension=0.0728), gravity=0.0,
                        time=TimeSpec(2.5e-4 * l0 / 0.001, 1.5, 100),
                        probes=(ProbeSpec("centre-pressure", "fluid-pressure", tuple([0.0] * d)),)))
    # the calibration scene: coarse enough for gradients through a whole window in a
    # test, in float64 (cg_tol 1e-12) so that the derivative is not round-off; the column probe
    # is smooth (differentiable) and reads the drop's height through its centre
    out.append(Case("drop-coarse-2d", "2D water drop, R = 1 cm at R = 5 l0, 10% mode-2 deformation, float64: the "
                    "surface-tension calibration scene (mode-2 period 0.30 s = 150 steps)",
                    SceneSpec("drop", 2, (0.02, 0.02), 0.01, 0.002, radius=0.01, deformation=0.1),
                    fluid=fluid, gravity=0.0, time=TimeSpec(2e-3, 0.08, 40),
                    solver=Solver().replace(precision="float64", cg_tol=1e-12),
                    probes=(ProbeSpec("column", "wave-column", (0.0,)),)))
    return tuple(out)


CASES = {c.name: c for c in (_still_water_2d(), _still_water_3d(), _dam_break_2d(), _dam_break_3d(), *_VALIDATION,
                             *_PAPER, _slab(), *_drops())}


def get(name: str) -> Case:
    if name not in CASES:
        close = difflib.get_close_matches(name, CASES, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise KeyError(f"case: {name!r} is not a built-in case{hint}; known: {', '.join(CASES)}")
    return CASES[name]
