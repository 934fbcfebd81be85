"""The traced parameters of a run as one pytree: what `jax.grad`, `jax.jvp` and `jax.vmap` act on.

    sim = Simulation(case)
    params = sim.params()                       # the case's values
    params = params._replace(heave_omega=8.3)   # any field, a traced value or a batch
    out = sim.rollout(params, n_steps=200)

Each field is a scalar (or, for a batch, an array of one common leading shape). Which terms exist
at all stays static and comes from the case: a case without heave compiles no heave code, so
changing `heave_amplitude` there has no effect, and a case without surface tension compiles none
(give it a positive `fluid.surface_tension` to fit one). The solver reads them split into its two
internal pytrees, `config.Physics` (fluid and gravity) and `motion.Excitation` (tank motion).
"""
from __future__ import annotations

from typing import NamedTuple

MOTION = ("heave_amplitude", "heave_omega", "sway_amplitude", "sway_omega", "sway_duration")
FLUID = ("density", "viscosity", "surface_tension")


class Params(NamedTuple):
    heave_amplitude: object = 0.0  # a_v, m
    heave_omega: object = 0.0  # omega_v, rad/s
    sway_amplitude: object = 0.0  # a_h, m
    sway_omega: object = 0.0  # omega_h, rad/s
    sway_duration: object = 0.0  # s
    density: object = 1000.0  # kg/m^3
    viscosity: object = 1.0e-6  # kinematic, m^2/s
    surface_tension: object = 0.0  # N/m
    gravity: object = 9.81  # m/s^2, its magnitude; it points along -e_last

    # the case-file name of each field (the names `sweep` and `jaxmps fit` take)
    @staticmethod
    def case_field(name: str) -> str:
        return f"motion.{name}" if name in MOTION else f"fluid.{name}" if name in FLUID else name


FIELDS = Params._fields
CASE_FIELDS = {Params.case_field(n): n for n in FIELDS}  # "motion.heave_omega" -> "heave_omega"


def of_case(case, dtype) -> Params:
    """The case's values, as arrays of the solver's precision."""
    import jax.numpy as jnp
    value = lambda n: getattr(case.motion, n) if n in MOTION else getattr(case.fluid, n) if n in FLUID else case.gravity
    return Params(*(jnp.asarray(value(n), dtype) for n in FIELDS))


def split(params: Params, model):
    """(Physics, Excitation or None): the solver's own pytrees, for any common leading shape S of
    the fields (gravity becomes an S + (D,) vector along -e_last). Excitation is None where the
    model has no tank motion."""
    import jax.numpy as jnp

    from .config import Physics
    from .motion import Excitation
    dtype = model.solver.dtype
    shape = jnp.broadcast_shapes(*(jnp.shape(v) for v in params))
    leaf = lambda n: jnp.broadcast_to(jnp.asarray(getattr(params, n), dtype), shape)
    gravity = jnp.zeros((*shape, model.dimension), dtype).at[..., -1].set(-leaf("gravity"))
    physics = Physics(leaf("density"), leaf("viscosity"), gravity, leaf("surface_tension"))
    excitation = Excitation(*(leaf(n) for n in MOTION)) if model.tank_acceleration is not None else None
    return physics, excitation
