"""From a case to a run: `build(case)` makes, once, everything a run needs (`simulation.Setup`:
scene, model, probes, parameters, and the start, settled for `time.settle` seconds if the case
asks, with its initial wave); `build_parts` the compiled parts alone."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import probes as pb
from . import scene as sc
from . import theory
from .motion import Motion
from .params import of_case
from .progress import Progress
from .simulation import Setup, Simulation, settle
from .step import make_model, stepper


def build_scene(case):
    """The particle scene of `case`, its fluid on the scheme's lattice."""
    s = case.scene
    packing = case.solver.fluid_packing(s.dimension)
    if s.type in ("tank", "box"):
        walls = wall_model(s.walls, s.dimension, packing)
        make = sc.tank(s.tank, s.depth, s.l0, name=case.name, packing=packing, walls=walls) if s.type == "tank" \
            else sc.box(s.tank, s.blocks, s.l0, name=case.name, packing=packing, walls=walls)
        if s.wall_velocity == "slip":
            if make.planes is None:
                raise ValueError("scene.wall_velocity: 'slip' needs walls as planes; scene.walls = 'auto' made this "
                                 f"{s.dimension}D scene on the {packing} lattice of wall particles")
            make = dataclasses.replace(make, planes=dataclasses.replace(make.planes, slip=True))
        return make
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
    return sc.free_body(inside, (np.full(s.dimension, -reach), np.full(s.dimension, reach)), s.l0, name=case.name,
                        packing=packing)


def wall_model(walls: str, dimension: int, packing: str) -> str:
    """The wall model `scene.walls` names; "auto": planes in 3D on the square lattice (measured
    better there: period, damping, a dam break's front, cost), wall particles otherwise (2D, whose
    default hexagonal packing's waves are better on them, and the fcc packing, whose waves on
    planes run 5% fast: docs/method-choices.md, "Walls as planes")."""
    if walls != "auto":
        return walls
    return "planes" if dimension == 3 and packing == "square" else "particles"


def build_probes(case, scene):
    """The probes of `case` on `scene`."""
    out = []
    for p in case.probes:
        if p.kind == "wave":
            out.append(pb.wave_highest(p.name, scene, p.position))
        elif p.kind == "wave-column":
            out.append(pb.wave_column(p.name, scene, p.position))
        elif p.kind == "wall-max":
            out.append(pb.wall_max_elevation(p.name, scene))
        elif p.kind == "fluid-pressure":
            out.append(pb.fluid_pressure(p.name, scene, p.position))
        else:
            out.append(pb.wall_pressure(p.name, scene, p.position, density=case.fluid.density, gravity=case.gravity))
    return out


def build_model(case, scene):
    """The step's static model of this case on `scene` (no settling, no start state)."""
    m = case.motion
    motion = Motion(scene.dimension, heave=m.heave_amplitude > 0, sway=m.sway_amplitude > 0)
    return make_model(scene, case.fluid, case.solver, case.time.dt, gravity=case.gravity,
                      tank_acceleration=motion.tank_acceleration if motion.active else None)


def build_parts(case):
    """(scene, model, probes): the compiled parts alone, without a start (no settling)."""
    scene = build_scene(case)
    model = build_model(case, scene)  # first: a float64 model turns on x64, which the probes' constants need
    return scene, model, tuple(build_probes(case, scene))


def build(case, settle_start: bool = True) -> Setup:
    """Everything a run needs, made once: scene, model, probes, parameters and the start
    (the lattice, settled for `time.settle` seconds if asked, with the initial wave's
    velocity field). `settle_start=False` leaves the lattice unsettled: for a run whose state
    comes from elsewhere (a resumed file), where settling would be work thrown away."""
    scene, model, probes = build_parts(case)
    settled = settle(model, case.time.settle if settle_start else 0.0)
    init_fn, _ = stepper(model)
    start = init_fn(position=settled.position, velocity=initial_velocity(case, scene), pressure=settled.pressure)
    if settle_start:
        probes = probes_at_rest(case, probes, start)
    return Setup(case, scene, model, probes, of_case(case, model.solver.dtype), start)


def initial_velocity(case, scene):
    """The linear standing wave of `initial_mode` at its zero crossing: a flat surface and the
    potential-flow velocity u = grad phi, phi = (A omega / k) cosh(k z) / sinh(k h) cos(k x)
    (z from the bottom), so the surface then follows eta = A sin(omega t) cos(k x). Starting
    from velocity, not from a displaced surface, keeps the particle spacing exact."""
    s = case.scene
    v = np.zeros_like(scene.position)
    if s.type != "tank" or not (s.initial_mode and s.initial_amplitude):
        return v
    B, h, A = s.tank[0], s.depth, s.initial_amplitude
    k = s.initial_mode * np.pi / B
    w = theory.omega_n(s.initial_mode, B, h, case.gravity)
    r = scene.position[: scene.n_fluid]
    x, z = r[:, 0], r[:, -1]
    v[: scene.n_fluid, 0] = -A * w * np.cosh(k * z) / np.sinh(k * h) * np.sin(k * x)
    v[: scene.n_fluid, -1] = A * w * np.sinh(k * z) / np.sinh(k * h) * np.cos(k * x)
    return v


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


def probes_at_rest(case, probes, start):
    """The case's probes with each elevation probe's zero on its start: a case that settles
    reads 0 on its settled still water (the lattice sinks by a fraction of a spacing as it
    settles); one that does not keeps the zero of the scene as packed."""
    return tuple(p.at_rest(start) for p in probes) if case.time.settle > 0 else tuple(probes)


def run(case, t_end: float | None = None, *, progress: bool = False, **run_kwargs):
    """Build `case`, settle if it asks, start its initial wave and run to t_end (default
    time.t_end); `progress` shows a bar (tqdm, in simulated seconds; also in Jupyter);
    `run_kwargs` go to `Simulation.run` (on_chunk, throw, ...)."""
    sim = Simulation(build(case))
    t_end = case.time.t_end if t_end is None else t_end
    if not progress:
        return sim.run(t_end=t_end, **run_kwargs)
    bar = Progress(case.name, int(math.ceil(t_end / case.time.dt - 1e-9)), case.time.dt, quiet=False)
    inner = run_kwargs.pop("on_chunk", None)

    def on_chunk(chunk):
        bar.advance(int(chunk.state.step))
        if inner is not None:
            inner(chunk)
    try:
        return sim.run(t_end=t_end, on_chunk=on_chunk, **run_kwargs)
    finally:
        bar.close()
