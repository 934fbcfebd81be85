"""Named cases: a scene, its fluid and solver settings, time stepping, probes and output.

A case is plain data (frozen dataclasses) that `build` turns into a scene, a model and probes;
the CLI runs cases by name and a user can copy one and edit it.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .config import Fluid, Solver

SCENE_TYPES = ("tank", "box", "drop")
PROBE_KINDS = ("wave", "wave-column", "wall-max", "pressure")


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    type: str = "tank"  # tank | box | drop
    dimension: int = 2
    tank: tuple = (1.0, 0.4)  # inner size (width[, length], height) in m; the box size for "box"
    depth: float = 0.2  # still-water depth (tank), m
    l0: float = 0.02  # particle spacing, m
    blocks: tuple = ()  # fluid blocks ((lo...), (hi...)) for "box"
    radius: float = 0.0  # drop radius, m
    shape: str = "circle"  # drop shape: circle | square

    def __post_init__(self):
        if self.type not in SCENE_TYPES:
            raise ValueError(f"scene.type: {self.type!r} is not one of {SCENE_TYPES}")
        if self.dimension not in (2, 3):
            raise ValueError(f"scene.dimension: {self.dimension!r} must be 2 or 3")
        if not (isinstance(self.l0, (int, float)) and self.l0 > 0):
            raise ValueError(f"scene.l0: {self.l0!r} must be a positive length in m")
        if self.type in ("tank", "box") and len(self.tank) != self.dimension:
            raise ValueError(f"scene.tank: {list(self.tank)} must have {self.dimension} entries in {self.dimension}D")
        if self.type == "tank" and not (0 < self.depth <= self.tank[-1]):
            raise ValueError(f"scene.depth: {self.depth!r} m must be in (0, tank height {self.tank[-1]} m]")


@dataclasses.dataclass(frozen=True)
class TimeSpec:
    dt: float = 2e-3  # s
    t_end: float = 1.0  # s
    chunk_steps: int = 100  # steps per compiled chunk (between checks, saves and progress)

    def __post_init__(self):
        for f in ("dt", "t_end"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"time.{f}: {v!r} must be a positive number of seconds")
        if not (isinstance(self.chunk_steps, int) and self.chunk_steps >= 1):
            raise ValueError(f"time.chunk_steps: {self.chunk_steps!r} must be an integer >= 1")


@dataclasses.dataclass(frozen=True)
class ProbeSpec:
    name: str
    kind: str  # wave | wave-column | wall-max | pressure
    position: tuple = ()  # horizontal (x[, y]) for wave probes; a point for pressure; () for wall-max

    def __post_init__(self):
        if self.kind not in PROBE_KINDS:
            raise ValueError(f"probes.kind: {self.kind!r} (probe {self.name!r}) is not one of {PROBE_KINDS}")


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    description: str = ""
    scene: SceneSpec = SceneSpec()
    fluid: Fluid = Fluid()
    solver: Solver = Solver()
    time: TimeSpec = TimeSpec()
    probes: tuple = ()
    gravity: float = 9.81  # m/s^2, along -e_last

    def build_scene(self):
        from . import scene as sc
        s = self.scene
        if s.type == "tank":
            return sc.tank(s.tank, s.depth, s.l0, name=self.name)
        if s.type == "box":
            return sc.box(s.tank, s.blocks, s.l0, name=self.name)
        r = s.radius
        if not r > 0:
            raise ValueError(f"scene.radius: {r!r} must be a positive drop radius in m")
        if s.shape == "circle":
            inside = lambda x: np.linalg.norm(x, axis=1) < r
        elif s.shape == "square":
            inside = lambda x: np.all(np.abs(x) < r, axis=1)
        else:
            raise ValueError(f"scene.shape: {s.shape!r} is not one of ('circle', 'square')")
        return sc.free_body(inside, (np.full(s.dimension, -r), np.full(s.dimension, r)), s.l0, name=self.name)

    def build_probes(self, scene):
        from . import probes as pb
        out = []
        for p in self.probes:
            if p.kind == "wave":
                out.append(pb.wave_highest(p.name, scene, p.position))
            elif p.kind == "wave-column":
                out.append(pb.wave_column(p.name, scene, p.position))
            elif p.kind == "wall-max":
                out.append(pb.wall_max_elevation(p.name, scene))
            else:
                out.append(pb.wall_pressure(p.name, scene, p.position))
        return out

    def n_steps(self) -> int:
        return int(math.ceil(self.time.t_end / self.time.dt - 1e-9))


def _still_water_2d():
    return Case("still-water-2d", "2D tank at rest: hydrostatic pressure, no spurious flow",
                SceneSpec("tank", 2, (1.0, 0.4), 0.2, 0.02), time=TimeSpec(2e-3, 5.0, 100),
                probes=(ProbeSpec("bottom-centre", "pressure", (0.5, -0.01)),
                        ProbeSpec("centre", "wave", (0.5,)), ProbeSpec("centre-column", "wave-column", (0.5,))))


def _still_water_3d():
    return Case("still-water-3d", "small 3D tank at rest",
                SceneSpec("tank", 3, (0.2, 0.2, 0.2), 0.1, 0.02), time=TimeSpec(2e-3, 1.0, 50),
                probes=(ProbeSpec("bottom-centre", "pressure", (0.1, 0.1, -0.01)),
                        ProbeSpec("centre", "wave", (0.1, 0.1))))


def _dam_break_2d():
    return Case("dam-break-2d", "water column 0.25 m x 0.5 m collapsing in a closed 1.0 m x 0.6 m box "
                "(Martin & Moyce / Koshizuka & Oka geometry)",
                SceneSpec("box", 2, (1.0, 0.6), l0=0.01, blocks=(((0.0, 0.0), (0.25, 0.5)),)),
                time=TimeSpec(2.5e-4, 1.0, 200),
                probes=(ProbeSpec("right-wall-pressure", "pressure", (1.01, 0.05)),))


CASES = {c.name: c for c in (_still_water_2d(), _still_water_3d(), _dam_break_2d())}


def get(name: str) -> Case:
    if name not in CASES:
        import difflib
        close = difflib.get_close_matches(name, CASES, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise KeyError(f"case: {name!r} is not a built-in case{hint}; known: {', '.join(CASES)}")
    return CASES[name]
