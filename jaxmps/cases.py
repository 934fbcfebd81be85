"""Named cases: a scene, its fluid and solver settings, time stepping, probes and output.

A case is plain data (frozen dataclasses) that `build` turns into a scene, a model and probes;
the CLI runs cases by name and a user can copy one and edit it.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import theory
from .config import Fluid, Solver

SCENE_TYPES = ("tank", "box", "drop")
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
class MotionSpec:
    """Tank motion (see jaxmps.motion for signs and phases). Zero amplitude: that motion is off
    and compiles no code."""

    heave_amplitude: float = 0.0  # a_v, m
    heave_omega: float = 0.0  # omega_v, rad/s
    sway_amplitude: float = 0.0  # a_h, m
    sway_omega: float = 0.0  # omega_h, rad/s
    sway_duration: float = 0.0  # s

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and v >= 0):
                raise ValueError(f"motion.{f.name}: {v!r} must be a number >= 0")
        if self.heave_amplitude > 0 and self.heave_omega <= 0:
            raise ValueError(f"motion.heave_omega: {self.heave_omega!r} must be > 0 when heave_amplitude > 0")
        if self.sway_amplitude > 0 and (self.sway_omega <= 0 or self.sway_duration <= 0):
            raise ValueError("motion.sway_omega / sway_duration: must be > 0 when sway_amplitude > 0")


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
            if courant > self.solver.courant_max:
                raise ValueError(
                    f"time.dt: {t.dt!r} s is too large for l0 = {s.l0} m: the expected speed {speed:.3g} m/s "
                    f"({why}) gives a Courant number {courant:.3g} above solver.courant_max = "
                    f"{self.solver.courant_max}; use dt <= {self.solver.courant_max * s.l0 / speed:.3g} s")

    def build_scene(self):
        from . import scene as sc
        s = self.scene
        packing = self.solver.fluid_packing(s.dimension)
        if s.type == "tank":
            return sc.tank(s.tank, s.depth, s.l0, name=self.name, packing=packing)
        if s.type == "box":
            return sc.box(s.tank, s.blocks, s.l0, name=self.name, packing=packing)
        r = s.radius
        if not r > 0:
            raise ValueError(f"scene.radius: {r!r} must be a positive drop radius in m")
        if not (-0.5 < s.deformation < 0.5):
            raise ValueError(f"scene.deformation: {s.deformation!r} must lie in (-0.5, 0.5)")
        if s.shape == "circle":
            inside = lambda x: np.linalg.norm(x, axis=1) < r * (1 + s.deformation * _mode2(x))
        elif s.shape == "square":
            inside = lambda x: np.all(np.abs(x) < r, axis=1)
        else:
            raise ValueError(f"scene.shape: {s.shape!r} is not one of ('circle', 'square')")
        reach = r * (1 + abs(s.deformation))
        return sc.free_body(inside, (np.full(s.dimension, -reach), np.full(s.dimension, reach)), s.l0, name=self.name,
                            packing=packing)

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
            elif p.kind == "fluid-pressure":
                out.append(pb.fluid_pressure(p.name, scene, p.position))
            else:
                out.append(pb.wall_pressure(p.name, scene, p.position))
        return out

    def build(self):
        """(scene, model, probes, excitation): everything a run needs."""
        from .motion import Excitation, Motion
        from .step import make_model
        scene = self.build_scene()
        m = self.motion
        motion = Motion(scene.dimension, heave=m.heave_amplitude > 0, sway=m.sway_amplitude > 0)
        model = make_model(scene, self.fluid, self.solver, self.time.dt, gravity=self.gravity,
                           tank_acceleration=motion.tank_acceleration if motion.active else None)
        dt = model.solver.dtype
        import jax.numpy as jnp
        excitation = None
        if motion.active:
            excitation = Excitation(*(jnp.asarray(getattr(m, f), dt) for f in
                                      ("heave_amplitude", "heave_omega", "sway_amplitude", "sway_omega",
                                       "sway_duration")))
        return scene, model, self.build_probes(scene), excitation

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
            if not dataclasses.is_dataclass(sub) or name not in {f.name for f in dataclasses.fields(sub)}:
                raise ValueError(f"override: {key!r} is not a case field (section.field, e.g. 'scene.l0')")
            sections.setdefault(section, {})[name] = value
        replaced = {sec: dataclasses.replace(getattr(self, sec), **kv) for sec, kv in sections.items()}
        return dataclasses.replace(self, **top, **replaced)

    def at_resolution(self, l0: float) -> "Case":
        """The same case at spacing l0, with dt scaled by the same factor (same Courant number)."""
        return self.override({"scene.l0": l0, "time.dt": self.time.dt * l0 / self.scene.l0})

    def run(self, t_end: float | None = None, *, progress: bool = False, **run_kwargs):
        """Build, settle if asked, start the initial wave and run to t_end (default time.t_end);
        `progress` shows a bar (tqdm, in simulated seconds; also in Jupyter); `run_kwargs` go
        to `Simulation.run` (on_chunk, throw, ...)."""
        from .simulate import Simulation
        sim = Simulation(self)
        t_end = self.time.t_end if t_end is None else t_end
        if progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=round(t_end, 6), unit="s", desc=self.name,
                       bar_format="{desc}: {percentage:3.0f}%|{bar}| t={n:.3f}/{total:.3f} s [{elapsed}<{remaining}]")
            inner = run_kwargs.pop("on_chunk", None)

            def on_chunk(chunk):
                bar.update(round(float(chunk.state.time) - bar.n, 6))
                if inner is not None:
                    inner(chunk)
            run_kwargs["on_chunk"] = on_chunk
        try:
            return sim.run(t_end=t_end, **run_kwargs)
        finally:
            if progress:
                bar.close()

    def initial_state(self, simulation, scene):
        """The state at t = 0: the lattice, settled for `time.settle` seconds if asked (positions
        and pressure), with the initial wave's velocity field."""
        from .simulate import settle
        settled = settle(simulation.model, self.time.settle)
        return simulation.init_fn(position=settled.position, velocity=self.initial_velocity(scene),
                                  pressure=settled.pressure)

    def initial_velocity(self, scene):
        """The linear standing wave of `initial_mode` at its zero crossing: a flat surface and the
        potential-flow velocity u = grad phi, phi = (A omega / k) cosh(k z) / sinh(k h) cos(k x)
        (z from the bottom), so the surface then follows eta = A sin(omega t) cos(k x). Starting
        from velocity, not from a displaced surface, keeps the particle spacing exact."""
        s = self.scene
        v = np.zeros_like(scene.position)
        if s.type != "tank" or not (s.initial_mode and s.initial_amplitude):
            return v
        from .theory import omega_n
        B, h, A = s.tank[0], s.depth, s.initial_amplitude
        k = s.initial_mode * np.pi / B
        w = omega_n(s.initial_mode, B, h, self.gravity)
        r = scene.position[: scene.n_fluid]
        x, z = r[:, 0], r[:, -1]
        v[: scene.n_fluid, 0] = -A * w * np.cosh(k * z) / np.sinh(k * h) * np.sin(k * x)
        v[: scene.n_fluid, -1] = A * w * np.sinh(k * z) / np.sinh(k * h) * np.cos(k * x)
        return v

    def n_steps(self) -> int:
        return int(math.ceil(self.time.t_end / self.time.dt - 1e-9))


def _mode2(x):
    """The mode-2 shape function at points x: cos(2 theta) in 2D (theta from the x axis), the
    Legendre P2(cos theta) in 3D (theta from the z axis); 0 at the centre, where theta is
    undefined (a lattice with a point there, the hexagonal one, keeps that point inside)."""
    rr2 = np.sum(x**2, axis=1)
    at_centre = rr2 == 0.0
    rr2 = np.where(at_centre, 1.0, rr2)
    if x.shape[1] == 2:
        shape = (x[:, 0] ** 2 - x[:, 1] ** 2) / rr2
    else:
        shape = 0.5 * (3 * x[:, -1] ** 2 / rr2 - 1)
    return np.where(at_centre, 0.0, shape)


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


def _still_water_2d():
    # settled 1 s: the lattice is not the discrete equations' rest state, and the stable step,
    # neutral about rest, keeps what the lattice start excites (7% of sqrt(g h) unsettled)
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
_VALIDATION = (
    _tank_case("free-decay-2d", "linear sloshing: mode-1 surface of 5 mm released in the 2D tank", 2, 0.02, 2e-3,
               6.0, mode=1, amplitude=0.005, height=0.4),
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
                    solver=Solver(precision="float64", cg_tol=1e-12),
                    probes=(ProbeSpec("column", "wave-column", (0.0,)),)))
    return tuple(out)


CASES = {c.name: c for c in (_still_water_2d(), _still_water_3d(), _dam_break_2d(), *_VALIDATION, *_PAPER, *_drops())}


def get(name: str) -> Case:
    if name not in CASES:
        import difflib
        close = difflib.get_close_matches(name, CASES, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise KeyError(f"case: {name!r} is not a built-in case{hint}; known: {', '.join(CASES)}")
    return CASES[name]
