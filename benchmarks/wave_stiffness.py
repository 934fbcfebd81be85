"""The restoring stiffness of the mode-1 standing wave, measured statically, by depth band.

    .venv/bin/python benchmarks/wave_stiffness.py [--l0 0.02] [--steps 5]

A settled 2D tank (1 m wide, 0.2 m deep) is deformed by the linear mode-1 displacement field
xi = A grad(cosh(k z) cos(k x) / (k sinh(k h))) (divergence-free, so no density change to first
order) with A = +-4 mm, released at rest, and advanced a few steps. The modal acceleration
(velocity projected on the mode's field, divided by the elapsed time) gives omega_eff^2, which
linear theory says is omega_1^2. Splitting the projection by depth bands shows where a wrong
stiffness comes from. Prints a table; fast enough (about 30 s) to iterate on the method with.
"""
from __future__ import annotations

import argparse

import numpy as np

from jaxmps import casefile, cases
from jaxmps import theory as th
from jaxmps.simulation import Simulation, settle


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--l0", type=float, default=0.02)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--amplitude", type=float, default=0.004)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="override a case field, e.g. solver.operators.gradient=classic (repeatable)")
    args = ap.parse_args()
    base = cases.get("free-decay-2d").at_resolution(args.l0).override({"scene.initial_amplitude": 0.0})
    c = casefile.apply_sets(base, args.set)  # the CLI's --set: same parsing and checks
    scene, model, _ = c.build_parts()
    h, k, nf, dt = c.scene.depth, np.pi / c.scene.tank[0], scene.n_fluid, model.dt
    settled = np.asarray(settle(model, 2.0).position)

    def field(r):
        x, z = r[:, 0], r[:, 1]
        return np.stack([-np.cosh(k * z) * np.sin(k * x), np.sinh(k * z) * np.cos(k * x)], 1) / np.sinh(k * h)

    sim = Simulation(model, args.steps)
    f0 = field(settled[:nf])
    velocities = []
    for sign in (1.0, -1.0):
        r = settled.copy()
        r[:nf] += sign * args.amplitude * f0
        out = sim.run(n_steps=args.steps, state=sim.init_fn(position=r))
        assert out.ok, out.message
        velocities.append(np.asarray(out.state.velocity[:nf]))
    du = 0.5 * (velocities[0] - velocities[1])  # odd part: the response to the deformation
    scale = (f0 * f0).sum() * args.steps * dt * args.amplitude * th.omega_n(1, c.scene.tank[0], h) ** 2
    total = -(du * f0).sum() / scale
    print(f"l0 = {args.l0} m, {args.steps} steps: omega_eff^2 / omega_1^2 = {total:.3f} (linear theory: 1)")
    print("| depth band [m] | share of omega_eff^2 / omega_1^2 | share in linear theory |")
    print("|---|---|---|")
    z = settled[:nf, 1]
    for lo in np.arange(0.0, h - 1e-9, 0.04):
        band = (z >= lo) & (z < lo + 0.04)
        print(f"| {lo:.2f}-{lo + 0.04:.2f} | {-(du[band] * f0[band]).sum() / scale:.3f} | "
              f"{(f0[band] ** 2).sum() / (f0 ** 2).sum():.3f} |")


if __name__ == "__main__":
    main()
