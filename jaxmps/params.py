"""The traced parameters of a run, declared once: `TRACED` is the one list, and `Params` (the
pytree the step reads), the case's `fluid` and `motion` sections (`Fluid`, `MotionSpec`) and
the case-file keys (`CASE_FIELDS`, with units and meanings) are all made from it.

    sim = Simulation(case)
    params = sim.params()                       # the case's values
    params = params._replace(heave_omega=8.3)   # any field, a traced value or a batch
    out = sim.rollout(params, n_steps=200)

Each field is a scalar (or, for a batch, an array of one common leading shape). Which terms exist
at all stays static and comes from the case: a case without heave compiles no heave code, so
changing `heave_amplitude` there has no effect, and a case without surface tension compiles none
(give it a positive `fluid.surface_tension` to fit one).
"""
from __future__ import annotations

import collections
import dataclasses
from typing import NamedTuple

import numpy as np


class Field(NamedTuple):
    """One traced parameter: its name, the case section it is written in ("" for the top level),
    its default, unit and meaning, and the smallest value allowed (`strict`: the bound excluded)."""

    name: str
    section: str
    default: float
    unit: str
    meaning: str
    lower: float = 0.0
    strict: bool = False

    @property
    def key(self) -> str:
        """The case-file key: "motion.heave_omega", "fluid.density", "gravity"."""
        return f"{self.section}.{self.name}" if self.section else self.name


TRACED = (
    Field("heave_amplitude", "motion", 0.0, "m", "vertical tank motion a_v: z_tank = a_v cos(omega_v t); 0: off"),
    Field("heave_omega", "motion", 0.0, "rad/s", "heave angular frequency omega_v"),
    Field("sway_amplitude", "motion", 0.0, "m",
          "horizontal perturbation a_h: x_tank = a_h sin(omega_h t), tapered off; 0: off"),
    Field("sway_omega", "motion", 0.0, "rad/s", "sway angular frequency omega_h"),
    Field("sway_duration", "motion", 0.0, "s", "sway duration; the last part is a smooth taper to rest"),
    Field("density", "fluid", 1000.0, "kg/m^3", "fluid density", strict=True),
    Field("viscosity", "fluid", 1.0e-6, "m^2/s", "kinematic viscosity"),
    Field("surface_tension", "fluid", 0.0, "N/m",
          "surface-tension coefficient sigma; 0 compiles no surface-tension code"),
    Field("gravity", "", 9.81, "m/s^2", "gravitational acceleration, along -z (the last axis)"),
)
BY_NAME = {f.name: f for f in TRACED}
FIELDS = tuple(BY_NAME)
CASE_FIELDS = {f.key: f.name for f in TRACED}  # "motion.heave_omega" -> "heave_omega"
MOTION = tuple(f.name for f in TRACED if f.section == "motion")

Params = collections.namedtuple("Params", FIELDS, defaults=[f.default for f in TRACED])
Params.__doc__ = ("The traced parameters as one pytree (jax.grad, jax.jvp and jax.vmap act on it): "
                  + "; ".join(f"{f.name} ({f.unit})" for f in TRACED) + ".")


def check(field: Field, value):
    """Raise a ValueError naming the case key, the value and what is allowed."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)
    ok = ok and (value > field.lower if field.strict else value >= field.lower)
    if not ok:
        bound = f"> {field.lower:g}" if field.strict else f">= {field.lower:g}"
        raise ValueError(f"{field.key}: {value!r} must be a number {bound} ({field.unit})")


def _section(cls_name: str, section: str, doc: str, post_init=None):
    """A frozen dataclass of one case section's traced fields, each checked by `check`."""
    fields = [(f.name, float, dataclasses.field(default=f.default)) for f in TRACED if f.section == section]

    def __post_init__(self):
        for f in TRACED:
            if f.section == section:
                check(f, getattr(self, f.name))
        if post_init is not None:
            post_init(self)

    cls = dataclasses.make_dataclass(cls_name, fields, frozen=True, namespace={"__post_init__": __post_init__})
    cls.__doc__ = doc
    cls.__module__ = __name__
    return cls


def _motion_checks(m):
    if m.heave_amplitude > 0 and m.heave_omega <= 0:
        raise ValueError(f"motion.heave_omega: {m.heave_omega!r} must be > 0 when heave_amplitude > 0")
    if m.sway_amplitude > 0 and (m.sway_omega <= 0 or m.sway_duration <= 0):
        raise ValueError("motion.sway_omega / sway_duration: must be > 0 when sway_amplitude > 0")


Fluid = _section("Fluid", "fluid", "The fluid's traced properties (a case's [fluid] section).")
MotionSpec = _section("MotionSpec", "motion", "Tank motion (a case's [motion] section; jaxmps.motion has the signs "
                      "and phases). Zero amplitude: that motion is off and compiles no code.", _motion_checks)


def of_case(case, dtype) -> Params:
    """The case's values, as arrays of the solver's precision."""
    import jax.numpy as jnp  # params stays importable without jax (case files are checked before it loads)
    section = {"motion": case.motion, "fluid": case.fluid}
    value = lambda f: getattr(section[f.section], f.name) if f.section else getattr(case, f.name)
    return Params(*(jnp.asarray(value(f), dtype) for f in TRACED))


def as_arrays(params: Params, dtype) -> Params:
    """Every field as an array of `dtype`, all broadcast to one common leading shape (a batch's)."""
    import jax.numpy as jnp  # params stays importable without jax (case files are checked before it loads)
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in params))
    return Params(*(jnp.broadcast_to(jnp.asarray(v, dtype), shape) for v in params))


def of_model(model) -> Params:
    """A model's own values (its fluid and gravity, no tank motion), as arrays of its precision."""
    f = model.fluid
    return as_arrays(Params(density=f.density, viscosity=f.viscosity, surface_tension=f.surface_tension,
                            gravity=model.gravity), model.solver.dtype)
