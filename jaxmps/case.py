"""A case: a scene, its fluid and solver settings, time stepping, probes and output.

A case is plain data (frozen dataclasses) that `build` turns, once, into everything a run
needs (`simulation.Setup`); the shipped cases are in `cases.py`.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .config import GROUP_OF, Solver
from .params import Fluid, MotionSpec

SCENE_TYPES = ("tank", "box", "drop")
WALL_MODELS = ("auto", "particles", "planes")
WALL_VELOCITIES = ("no-slip", "slip")
PROBE_KINDS = ("wave", "wave-column", "wall-max", "pressure", "fluid-pressure")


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
    deformation: float = 0.0  # drop (circle): mode-2 deformation eps, r = R (1 + eps P2) (cos 2 theta in 2D)
    initial_mode: int = 0  # tank: start with the linear standing wave of mode n along x (0: at rest)
    initial_amplitude: float = 0.0  # tank: its surface amplitude A, m (eta = A sin(omega_n t) cos(n pi x / B))
    # tank, box: "particles" (a wall-particle lattice), "planes" (walls.py) or "auto": planes in 3D on
    # the square lattice, particles otherwise (docs/method-choices.md, "Walls as planes")
    walls: str = "auto"
    wall_velocity: str = "no-slip"  # the viscous term at walls as planes: "no-slip" or "slip"

    def __post_init__(self):
        if self.type not in SCENE_TYPES:
            raise ValueError(f"scene.type: {self.type!r} is not one of {SCENE_TYPES}")
        if self.dimension not in (2, 3):
            raise ValueError(f"scene.dimension: {self.dimension!r} must be 2 or 3")
        if not (isinstance(self.l0, (int, float)) and self.l0 > 0):
            raise ValueError(f"scene.l0: {self.l0!r} must be a positive length in m")
        if self.type in ("tank", "box") and len(self.tank) != self.dimension:
            raise ValueError(f"scene.tank: {list(self.tank)} must have {self.dimension} entries in {self.dimension}D")
        if self.walls not in WALL_MODELS:
            raise ValueError(f"scene.walls: {self.walls!r} is not one of {WALL_MODELS}")
        if self.wall_velocity not in WALL_VELOCITIES:
            raise ValueError(f"scene.wall_velocity: {self.wall_velocity!r} is not one of {WALL_VELOCITIES}")
        if self.wall_velocity == "slip" and self.walls == "particles":
            raise ValueError("scene.wall_velocity: 'slip' needs walls as planes (scene.walls = 'planes', or 'auto' in "
                             "3D); wall particles are at rest: no slip")
        if self.type == "tank" and not (0 < self.depth <= self.tank[-1]):
            raise ValueError(f"scene.depth: {self.depth!r} m must be in (0, tank height {self.tank[-1]} m]")


@dataclasses.dataclass(frozen=True)
class TimeSpec:
    dt: float = 2e-3  # s
    t_end: float = 1.0  # s
    chunk_steps: int = 100  # steps per compiled chunk (between checks, saves and progress)
    settle: float = 0.0  # s of damped relaxation of the lattice start before t = 0 (simulate.settle)

    def __post_init__(self):
        if not (isinstance(self.settle, (int, float)) and self.settle >= 0):
            raise ValueError(f"time.settle: {self.settle!r} must be a number of seconds >= 0")
        for f in ("dt", "t_end"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"time.{f}: {v!r} must be a positive number of seconds")
        if not (isinstance(self.chunk_steps, int) and self.chunk_steps >= 1):
            raise ValueError(f"time.chunk_steps: {self.chunk_steps!r} must be an integer >= 1")


@dataclasses.dataclass(frozen=True)
class ProbeSpec:
    name: str
    kind: str  # wave | wave-column | wall-max | pressure | fluid-pressure
    position: tuple = ()  # horizontal (x[, y]) for wave probes; a point for pressure; () for wall-max

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"probes.name: {self.name!r} must be a non-empty string")
        if self.kind not in PROBE_KINDS:
            raise ValueError(f"probes.kind: {self.kind!r} (probe {self.name!r}) is not one of {PROBE_KINDS}")


@dataclasses.dataclass(frozen=True)
class OutputSpec:
    frame_every: int = 0  # steps between saved frames (a multiple of time.chunk_steps); 0: every chunk

    def __post_init__(self):
        if not (isinstance(self.frame_every, int) and self.frame_every >= 0):
            raise ValueError(f"output.frame_every: {self.frame_every!r} must be an integer number of steps >= 0")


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
    motion: MotionSpec = MotionSpec()
    output: OutputSpec = OutputSpec()

    def __post_init__(self):
        # cross-field checks: each names the field, the value and what is allowed
        if not (isinstance(self.gravity, (int, float)) and self.gravity >= 0):
            raise ValueError(f"gravity: {self.gravity!r} must be a number of m/s^2 >= 0")
        s, t = self.scene, self.time
        every = self.output.frame_every
        if every and every % t.chunk_steps:
            raise ValueError(f"output.frame_every: {every} steps must be a multiple of time.chunk_steps "
                             f"= {t.chunk_steps} (frames are written between chunks)")
        if s.type == "box":
            if not s.blocks:
                raise ValueError("scene.blocks: a box needs at least one fluid block [[lo...], [hi...]]")
            for i, block in enumerate(s.blocks):
                lo, hi = (np.asarray(b, float) for b in block) if len(block) == 2 else (None, None)
                if lo is None or lo.shape != (s.dimension,) or hi.shape != (s.dimension,):
                    raise ValueError(f"scene.blocks[{i}]: {_plain(block)} must be [[lo...], [hi...]] with "
                                     f"{s.dimension} coordinates each")
                if np.any(lo < -1e-12) or np.any(hi > np.asarray(s.tank) + 1e-12) or np.any(hi <= lo):
                    raise ValueError(f"scene.blocks[{i}]: {_plain(block)} puts fluid outside the box "
                                     f"[0, {list(s.tank)}] (or is empty): each block must satisfy 0 <= lo < hi <= tank")
        if s.type in ("tank", "box"):
            for p in self.probes:
                _check_probe_inside(p, s)
        sigma = self.fluid.surface_tension
        if sigma > 0:
            # capillary waves at the particle scale (Brackbill, Kothe & Zemach 1992)
            dt_cap = math.sqrt(self.fluid.density * s.l0**3 / (2 * math.pi * sigma))
            if t.dt > dt_cap:
                raise ValueError(f"time.dt: {t.dt!r} s is above the capillary bound sqrt(rho l0^3 / (2 pi sigma)) = "
                                 f"{dt_cap:.3g} s for fluid.surface_tension = {sigma} N/m at l0 = {s.l0} m")
        speed, why = expected_speed(self)
        if speed > 0:
            courant = speed * t.dt / s.l0
            bound = self.solver.checks.courant_max
            if courant > bound:
                raise ValueError(
                    f"time.dt: {t.dt!r} s is too large for l0 = {s.l0} m: the expected speed {speed:.3g} m/s "
                    f"({why}) gives a Courant number {courant:.3g} above solver.checks.courant_max = "
                    f"{bound}; use dt <= {bound * s.l0 / speed:.3g} s")

    # building: `setup.py` (it imports jax; a case stays plain data that a case file is checked
    # into before jax loads, so these load it when called)
    def build_scene(self):
        """The particle scene of this case."""
        from .setup import build_scene
        return build_scene(self)

    def build_probes(self, scene):
        """The case's probes on `scene`."""
        from .setup import build_probes
        return build_probes(self, scene)

    def build_model(self, scene):
        """The step's static model of this case on `scene`."""
        from .setup import build_model
        return build_model(self, scene)

    def build_parts(self):
        """(scene, model, probes): the compiled parts alone, without a start (no settling)."""
        from .setup import build_parts
        return build_parts(self)

    def build(self, settle_start: bool = True):
        """Everything a run needs, made once (`simulation.Setup`): scene, model, probes,
        parameters and the settled start (`settle_start=False`: unsettled, see `setup.build`)."""
        from .setup import build
        return build(self, settle_start)

    def run(self, t_end: float | None = None, *, progress: bool = False, **run_kwargs):
        """Build and run to t_end (default time.t_end): `setup.run`."""
        from .setup import run
        return run(self, t_end, progress=progress, **run_kwargs)

    def override(self, changes: dict) -> "Case":
        """A copy with fields replaced; keys are "section.field", e.g. {"scene.l0": 0.01}."""
        # all changes first, one validation at the end: a change of l0 and dt together must not
        # fail on the intermediate case
        sections: dict = {}
        top: dict = {}
        for key, value in changes.items():
            section, _, name = key.partition(".")
            if not name and section in ("name", "description", "gravity"):
                top[section] = value
                continue
            sub = getattr(self, section, None) if section else None
            # the solver's fields sit in groups: "solver.pressure.cg_tol" or, by name, "solver.cg_tol"
            name = name.rpartition(".")[2] if section == "solver" else name
            known = GROUP_OF if section == "solver" else (
                {f.name for f in dataclasses.fields(sub)} if dataclasses.is_dataclass(sub) else ())
            if name not in known:
                raise ValueError(f"override: {key!r} is not a case field (section.field, e.g. 'scene.l0')")
            sections.setdefault(section, {})[name] = value
        replaced = {sec: self.solver.replace(**kv) if sec == "solver" else dataclasses.replace(getattr(self, sec), **kv)
                    for sec, kv in sections.items()}
        return dataclasses.replace(self, **top, **replaced)

    def at_resolution(self, l0: float) -> "Case":
        """The same case at spacing l0, with dt scaled by the same factor (same Courant number)."""
        return self.override({"scene.l0": l0, "time.dt": self.time.dt * l0 / self.scene.l0})

    def n_steps(self) -> int:
        return int(math.ceil(self.time.t_end / self.time.dt - 1e-9))


def _plain(x):
    return [_plain(v) for v in x] if isinstance(x, (tuple, list)) else x


def _check_probe_inside(p: ProbeSpec, s: SceneSpec):
    """A wave probe's line must cross the fluid region; a pressure point must lie within reach
    (1.5 l0) of the walls' particles, i.e. inside the tank grown by the wall layer."""
    size = np.asarray(s.tank, float)
    pos = np.asarray(p.position, float)
    if p.kind in ("wave", "wave-column"):
        if pos.shape != (s.dimension - 1,):
            raise ValueError(f"probes.position: {_plain(p.position)} (probe {p.name!r}) must have "
                             f"{s.dimension - 1} horizontal coordinate(s) in {s.dimension}D")
        if np.any(pos < 0) or np.any(pos > size[:-1]):
            raise ValueError(f"probes.position: {_plain(p.position)} (probe {p.name!r}) is outside the tank: "
                             f"each coordinate must lie in [0, {' x '.join(f'{v:g}' for v in size[:-1])}] m")
    elif p.kind == "pressure":
        if pos.shape != (s.dimension,):
            raise ValueError(f"probes.position: {_plain(p.position)} (probe {p.name!r}) must be a point with "
                             f"{s.dimension} coordinates")
        reach = 2.0 * s.l0
        if np.any(pos < -reach) or np.any(pos > size + reach):
            raise ValueError(f"probes.position: {_plain(p.position)} (probe {p.name!r}) is outside the tank: "
                             f"a wall-pressure point must lie within {reach:g} m of the tank "
                             f"[0, {_plain(size.tolist())}] m")


def expected_speed(case: Case) -> tuple[float, str]:
    """A speed scale for the Courant check of a case before it runs, and what it is made of.
    Tank: the shallow-water wave speed sqrt(g h) plus the tank's velocity amplitudes; box: the
    free-fall speed sqrt(2 g H) of the tallest fluid block; drop: none (0)."""
    s, m, g = case.scene, case.motion, case.gravity
    if s.type == "tank":
        v = math.sqrt(g * s.depth) + m.heave_amplitude * m.heave_omega + m.sway_amplitude * m.sway_omega
        return v, "sqrt(g depth) + tank velocity amplitudes"
    if s.type == "box" and s.blocks:
        height = max(float(hi[-1]) for _, hi in s.blocks)
        return math.sqrt(2 * g * height), "free fall from the top of the tallest block, sqrt(2 g H)"
    return 0.0, ""
