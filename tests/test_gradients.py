"""Gradients through a whole run (`rollout.rollout`), in float64: reverse mode equals forward
mode, and both equal central finite differences, for each traced parameter.

Loss: the mean square of a smooth probe over 40 steps, over the initial wave's amplitude squared
(the probe reads 0 on the flat surface the velocity-started wave begins from). Tolerances: grad
against jvp 1e-6 (the same derivative two ways, through a forward tangent solve and an adjoint
solve, each to cg_tol 1e-13: measured 3e-10 for a_v, 3e-7 for sigma with the paper's scheme), grad against central
differences 1e-4 with a relative step of 1e-5 (1e-3 for viscosity, whose effect over 40 steps
is so small that a 1e-5 step drowns in the solve's 1e-10 noise): truncation ~ h^2, noise
~ 1e-13 / h. sigma is checked in the tank with surface tension on: a coarse drop (R = 5 l0,
started on the lattice) is not smooth in sigma at the 1e-5 level (one-sided differences
differ by 30%: band and surface flags of lattice particles sit on their thresholds), which
matters for fitting sigma to drops and is noted for the calibration work."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmps import casefile, cases
from jaxmps.neighbors import allocate
from jaxmps.rollout import rollout
from jaxmps.step import stepper

AMPLITUDE = 0.005  # m: the tank's initial mode-1 wave
F64 = ['solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-13"]
STEPS = 40


def tank(*extra):
    return casefile.apply_sets(cases.get("parametric-2d"), ["scene.l0=0.05", "time.dt=0.005", "time.settle=0.0",
                                                            f"scene.initial_amplitude={AMPLITUDE}", *F64, *extra])


def tank_with_surface_tension():
    return tank("fluid.surface_tension=0.0728")


def prepared(build):
    """(step_fn, probes, start state, neighbour list with head-room, params, probe name): the
    functional core of the case's set-up."""
    setup = build().build()
    probes = [p for p in setup.probes if p.name == "side-column"]
    _, step_fn = stepper(setup.model)
    nbrs = allocate(setup.model, setup.start, headroom=32)
    return step_fn, probes, setup.start, nbrs, setup.params, probes[0].name


def loss_of(build, parameter):
    step_fn, probes, state, nbrs, params, name = prepared(build)

    def loss(value):
        _, readings, diags, overflow = rollout(step_fn, probes, state, nbrs, params._replace(**{parameter: value}),
                                               STEPS)
        return jnp.mean(readings[name] ** 2) / AMPLITUDE**2, overflow, diags

    return loss, getattr(params, parameter)


# heave: a relative step of 1e-7, because with the corrected operators the loss has a kink (a
# negative-pressure clamp or surface flag switching) between 1e-6 and 1e-5 of the default values:
# one-sided differences at 1e-5 read -0.68 and +0.21 around a derivative of -0.401, at 1e-7
# -0.40120 and -0.40112 (central: -0.4011575, equal to reverse mode to 1e-7); noise 1e-13 / h
@pytest.mark.parametrize("build, parameter, step", [(tank, "heave_amplitude", 1e-7), (tank, "heave_omega", 1e-7),
                                                    (tank, "viscosity", 1e-3),
                                                    (tank_with_surface_tension, "surface_tension", 1e-5)])
def test_gradient_equals_jvp_and_finite_differences(build, parameter, step):
    loss, x0 = loss_of(build, parameter)
    compiled = jax.jit(loss)  # one compiled forward program for the check and both differences
    value = lambda x: compiled(x)[0]
    _, overflow, diags = compiled(x0)
    assert not bool(overflow) and bool(jnp.all(diags.cg_residual <= 1e-13))
    reverse = float(jax.jit(jax.grad(lambda x: loss(x)[0]))(x0))
    forward = float(jax.jvp(lambda x: loss(x)[0], (x0,), (jnp.ones_like(x0),))[1])
    h = step * float(x0)
    central = float((value(x0 + h) - value(x0 - h)) / (2 * h))
    assert reverse != 0.0 and np.isfinite(reverse)
    assert forward == pytest.approx(reverse, rel=1e-6)
    assert central == pytest.approx(reverse, rel=1e-4)


def readings_and_gradient(f, a):
    """f(a) and the gradient of sum(f(a)^2), J^T 2 f, from one pass (jax.vjp)."""
    out, pullback = jax.vjp(f, a)
    return out, pullback(2.0 * out)[0]


def test_rematerialisation_and_segments_keep_values():
    """checkpoint_every recomputes instead of storing: the same readings and gradient (to
    round-off). segment_steps cuts the derivative's path through the state: same readings,
    a segment as long as the run changes nothing, shorter ones give another (truncated)
    gradient."""
    step_fn, probes, state, nbrs, params, name = prepared(tank)

    def readings(a, **kw):
        return rollout(step_fn, probes, state, nbrs, params._replace(heave_amplitude=a), STEPS, **kw)[1][name]

    a0 = params.heave_amplitude
    base, grads = None, {}
    for label, kw in {"plain": {}, "remat": {"checkpoint_every": 7}, "long segment": {"segment_steps": STEPS},
                      "segments": {"segment_steps": 10}}.items():
        # one compiled program gives the readings and the gradient of their sum of squares; the
        # plain rollout's readings are the reference the others must reproduce
        values, grad = jax.jit(lambda a: readings_and_gradient(lambda b: readings(b, **kw), a))(a0)
        base = np.asarray(values) if base is None else base
        np.testing.assert_allclose(np.asarray(values), base, rtol=0, atol=1e-12)
        grads[label] = float(grad)
    assert np.ptp(base) > 0  # the readings move: equal readings are not trivially equal
    assert grads["remat"] == pytest.approx(grads["plain"], rel=1e-9)
    assert grads["long segment"] == pytest.approx(grads["plain"], rel=1e-9)
    assert abs(grads["segments"] - grads["plain"]) > 1e-3 * abs(grads["plain"])
    with pytest.raises(ValueError, match="checkpoint_every"):
        rollout(step_fn, probes, state, nbrs, params, STEPS, checkpoint_every=0)
