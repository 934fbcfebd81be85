"""The run loop's checks: result codes for a step that is not accepted, what each means, and
what to change when the pressure solve is the cause. Checked inside jit (`classify`), reported
by the host."""
from __future__ import annotations

import jax.numpy as jnp

OK, NONFINITE, CG_FAILED, COURANT, ESCAPED = 0, 1, 2, 3, 4
CAUSES = {
    NONFINITE: "the state went non-finite (NaN or inf in position, velocity or pressure)",
    CG_FAILED: "the pressure solve did not converge",
    COURANT: "the Courant number passed its bound",
    ESCAPED: "more fluid particles left the domain than solver.checks.max_escaped allows (they are frozen and "
             "taken out of the flow; a run that loses this much fluid no longer conserves it)",
}


def classify(diag, model):
    """The result code of a step from its `step.Diagnostics`: the most severe cause wins."""
    s = model.solver
    code = jnp.int32(OK)
    code = jnp.where(diag.cg_residual > s.pressure.cg_tol, CG_FAILED, code)
    code = jnp.where(diag.courant > s.checks.courant_max, COURANT, code)
    code = jnp.where(diag.escaped > s.checks.max_escaped * model.scene.n_fluid, ESCAPED, code)
    code = jnp.where(~diag.finite, NONFINITE, code)
    return code


def solve_hint(solver, iterations: int) -> str:
    """What to change when a pressure solve stopped above cg_tol: a solve that ended before
    cg_maxiter stopped at the working precision's floor (the float32 rounding of the solution
    leaves a residual that grows with the system's size: benchmarks/results/float32_floor.md),
    which more iterations cannot pass."""
    if iterations >= solver.pressure.cg_maxiter:
        return f"; CG used all of solver.pressure.cg_maxiter = {solver.pressure.cg_maxiter}"
    if solver.compile.precision == "float32" and solver.pressure.residual_precision == "working":
        return ("; CG stopped at float32's floor for this system (it grows with the particle count): "
                "solver.pressure.residual_precision = \"float64\" reaches any cg_tol with float32 iterations, "
                "or loosen solver.pressure.cg_tol")
    return "; CG stopped at the working precision's floor for this system: loosen solver.pressure.cg_tol"


def failure_message(code: int, step_no: int, dt: float, values: dict, last_time: float, solver) -> str:
    """The message of a run stopped by `code` at step `step_no` (values: that step's diagnostics)."""
    message = (f"stopped at step {step_no} (t = {step_no * dt:.6g} s): {CAUSES[code]}; "
               f"max speed {values['max_speed']:.4g} m/s, Courant {values['courant']:.3g} "
               f"(bound {solver.checks.courant_max}), CG {int(values['cg_iterations'])} iterations "
               f"to residual {values['cg_residual']:.3g} (tol {solver.pressure.cg_tol}); "
               f"the last good state is t = {last_time:.6g} s")
    if code == CG_FAILED:
        message += solve_hint(solver, int(values["cg_iterations"]))
    return message
