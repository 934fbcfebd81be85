"""The still-water step's linear stability: the spectrum of one step's Jacobian.

Reference: still water at rest is an equilibrium, so a perturbation must not grow: every
eigenvalue of the step map (r, u) -> (r', u') inside the unit circle up to round-off and the
slow drift the target allows (1.002 per step, e-folding in 1 s at dt 2 ms). Measured at
l0 = 0.04 m (float64, pressure to 1e-12, benchmarks/linear_stability.py): the stable scheme
1.0000 (0.99997, no mode above 1 + 1e-6; 0.9998 with the excess weight at the atmosphere), the
paper's 1.998 (period-2 modes at the surface rows, slow modes up to 1.014; 1.955 in an earlier
table: the settled state is chaotic at the particle scale). Bound for the paper's scheme 1.5:
the test shows the difference is the scheme.
"""

import jax
import numpy as np
import pytest

from jaxmps import cases, linearise
from jaxmps.config import Solver
from jaxmps.linearise import nudged
from jaxmps.params import of_model




@pytest.mark.parametrize("scheme, low, high", [("stable", 0.99, 1.002),
                                              pytest.param("paper", 1.5, 3.0, marks=pytest.mark.slow)])
def test_still_water_spectral_radius(scheme, low, high):
    jax.config.update("jax_enable_x64", True)
    case = cases.get("still-water-2d").override({"scene.l0": 0.04, "solver.method.scheme": scheme,
                                                 "solver.compile.precision": "float64", "solver.pressure.cg_tol": 1e-12})
    s = linearise.spectrum(case, columns=500)
    assert low < s["radius"] < high, s["modes"][:3]


def test_scheme_settings():
    assert Solver().method.scheme == "stable"  # the default; the paper's scheme is one setting away
    assert Solver().replace(scheme="stable").virtual_weight == 4.0 and Solver().replace(scheme="paper").virtual_weight == 1.0
    assert Solver().replace(scheme="stable", surface_virtual=3).virtual_weight == 3.0
    assert Solver().replace(scheme="stable").fluid_packing(2) == "hexagonal"
    assert Solver().replace(scheme="stable").fluid_packing(3) == "square"
    assert Solver().replace(scheme="stable", packing="square").fluid_packing(2) == "square"
    assert Solver().replace(scheme="stable", packing="fcc").fluid_packing(3) == "fcc"
    with pytest.raises(ValueError, match="packing: 'fcc' is 3D only"):  # named before any compile
        cases.get("still-water-2d").override({"solver.method.packing": "fcc"}).build_scene()
    with pytest.raises(ValueError, match="solver.method.scheme: 'exact' is not one of"):
        Solver().replace(scheme="exact")
    with pytest.raises(ValueError, match="solver.method.surface_virtual: 0.5 must be a number >= 1"):
        Solver().replace(surface_virtual=0.5)
    with pytest.raises(ValueError, match="solver.method.packing: 'hex' is not one of"):
        Solver().replace(packing="hex")
    assert Solver().replace(scheme="stable").closure == "ramp" and Solver().replace(scheme="paper").closure == "flag"
    assert Solver().replace(scheme="stable", surface_closure="flag").closure == "flag"
    with pytest.raises(ValueError, match="solver.method.surface_closure: 'smooth' is not one of"):
        Solver().replace(surface_closure="smooth")
    assert Solver().replace(scheme="stable").virtual_excess == "last_pressure" and Solver().replace(scheme="paper").virtual_excess == "atmosphere"
    assert Solver().replace(scheme="stable", surface_virtual_excess="atmosphere").virtual_excess == "atmosphere"
    with pytest.raises(ValueError, match="solver.method.surface_virtual_excess: 'zero' is not one of"):
        Solver().replace(surface_virtual_excess="zero")
    assert Solver().replace(scheme="stable").deviation == "signed" and Solver().deviation == "signed"
    assert Solver().replace(density_deviation="compression").deviation == "compression"
    with pytest.raises(ValueError, match="solver.method.density_deviation: 'positive' is not one of"):
        Solver().replace(density_deviation="positive")


def test_compression_only_density_source_leaves_an_expansion_unsourced():
    # Reference: a tank at rest without gravity whose particles (walls too) sit 2% apart more
    # than the lattice has every number density below n0 and no velocity; with only the density
    # source (gamma 1) eq. 8 as written pulls it together (suction), the compression-only source
    # sees nothing to correct: the pressure is exactly 0 (the solve of b = 0 from 0).
    from jaxmps import casefile, cases
    from jaxmps.neighbors import allocate
    from jaxmps.step import stepper
    base = cases.get("still-water-2d").override({"scene.l0": 0.04})

    def pressure(deviation):
        sets = ['solver.method.scheme="stable"', "solver.method.gamma=1.0", "solver.method.clamp_negative_pressure=false",
                "gravity=0.0", f'solver.method.density_deviation="{deviation}"']
        scene, model, _ = casefile.apply_sets(base, sets).build_parts()
        init_fn, step_fn = stepper(model)
        state = init_fn(position=scene.position * 1.02)
        new, _, _ = jax.jit(step_fn)(state, allocate(model, state), of_model(model))
        return np.asarray(new.pressure[:scene.n_rows])

    assert pressure("signed").min() < -1.0  # Pa: suction
    assert np.all(pressure("compression") == 0.0)


def test_excess_virtual_particles_at_the_last_pressure_keep_a_steady_pressure():
    # Reference: with the excess weight's virtual particles at the row's last pressure p^n, the
    # surface row reads (w - 1) v (p - p^n) more than eq. 13 with weight 1, so when p^n is that
    # weight-1 solution it is the solution again, whatever w (float64, cg_tol 1e-12: equal to
    # 1e-9 of the largest pressure). The same weight at the atmosphere moves it (the check can fail).
    from jaxmps import casefile, cases
    from jaxmps.neighbors import allocate
    from jaxmps.step import stepper
    jax.config.update("jax_enable_x64", True)
    base = cases.get("still-water-2d").override({"scene.l0": 0.04})
    common = ['solver.method.scheme="stable"', 'solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-12",
              "solver.method.clamp_negative_pressure=false"]

    def pressure(sets, previous=None):
        scene, model, _ = casefile.apply_sets(base, [*common, *sets]).build_parts()
        init_fn, step_fn = stepper(model)
        state = init_fn()
        if previous is not None:
            state = state._replace(pressure=previous)
        new, _, _ = jax.jit(step_fn)(state, allocate(model, state), of_model(model))
        return new.pressure[:scene.n_rows], new.pressure, model.solver.virtual_weight

    p1, full, _ = pressure(["solver.method.surface_virtual=1"])
    p4, _, w = pressure(["solver.method.surface_virtual=4"], previous=full)
    assert w == 4.0
    scale = float(abs(p1).max())
    assert float(abs(p4 - p1).max()) < 1e-9 * scale
    atmosphere, _, _ = pressure(["solver.method.surface_virtual=4", 'solver.method.surface_virtual_excess="atmosphere"'], previous=full)
    assert float(abs(atmosphere - p1).max()) > 1e-3 * scale


def test_ramp_closure_share():
    # the flag closure is the flag; the ramp is 1 below surface_low, 0 above surface_high and
    # linear between, whatever the flag (0.8 and 0.97 by default)
    import jax.numpy as jnp
    from jaxmps.surface import closure_share
    ratio = jnp.array([0.5, 0.8, 0.885, 0.97, 1.0, 1.1])
    flag = jnp.array([True, True, False, True, False, False])
    assert closure_share(ratio, flag, Solver().replace(surface_closure="flag")).tolist() == [1.0, 1.0, 0.0, 1.0, 0.0, 0.0]
    ramp = closure_share(ratio, flag, Solver().replace(surface_closure="ramp"))
    assert ramp.tolist() == pytest.approx([1.0, 1.0, 0.5, 0.0, 0.0, 0.0], abs=1e-6)


def test_round_off_stays_round_off_in_the_stable_scheme():
    # Reference: two runs of the same scene that part by round-off must not part further in a
    # step that is stable at rest. The default case (heave at 2 omega_1, l0 = 0.02 m, float64,
    # cg_tol 1e-12), settled 1 s, run 1 s (500 steps) from that state and again with the
    # fluid positions moved by a random 1e-14 l0. Measured (benchmarks/results/sweep_equality.md,
    # after 2 s of settling): the stable scheme's probes differ by 3e-16 m and its wall pressure by
    # 1.4e-14 of its largest value after 1 s (5e-16 m after 5 s); the paper's by 5e-5 m and 0.59
    # (its first difference above 1e-9 m at step 189). After this test's 1 s of settling the paper's
    # reads 6e-6 m: the check fails on it. Bounds 1e-12 m and 1e-10: about a thousand times round-off.
    from jaxmps import casefile
    from jaxmps.simulation import Simulation
    jax.config.update("jax_enable_x64", True)
    case = casefile.apply_sets(cases.get("faraday-validation-probe-2d"),
                               ['solver.method.scheme="stable"', 'solver.compile.precision="float64"', "solver.pressure.cg_tol=1e-12",
                                "time.settle=1.0"])
    setup = case.build()
    sim = Simulation(setup, 125)
    state = setup.start
    a = sim.run(t_end=1.0, state=state)
    b = sim.run(t_end=1.0, state=nudged(state, setup.scene, 1e-14))
    assert a.ok and b.ok and len(a.time) == 500
    for name in ("probe-1-column", "side-column"):
        assert np.abs(np.asarray(a.probes[name]) - np.asarray(b.probes[name])).max() < 1e-12, name
    p = np.asarray(a.probes["wall-pressure"])
    assert np.abs(p - np.asarray(b.probes["wall-pressure"])).max() < 1e-10 * np.abs(p).max()
    # the heave does reach the probes: the runs are not at rest by construction
    assert np.ptp(p) > 0.1 * np.abs(p).max()


def test_a_settled_start_carries_its_pressure():
    # Reference: a settled tank is at rest, so its first steps must stay at rest. The stable
    # scheme's surface rows read the last pressure; a start that kept the settled positions but
    # not that pressure kicked the default case without its motion (l0 = 0.02 m, settled 2 s) to
    # 1.00% of sqrt(g h) within 0.1 s; with it 0.027% (measured; with the heave and sway on, 1.01%
    # against 0.16%). Bound 0.4%.
    from jaxmps import casefile
    case = casefile.apply_sets(cases.get("faraday-validation-probe-2d"),
                               ['solver.method.scheme="stable"', "time.t_end=0.1", "motion.heave_amplitude=0.0",
                                "motion.sway_amplitude=0.0"])
    r = case.run()
    assert r.ok
    assert np.asarray(r.diagnostics["max_speed"]).max() < 0.004 * np.sqrt(9.81 * case.scene.depth)
