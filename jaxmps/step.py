"""One MPS time step (the fractional step of docs/method.md), as an `init_fn, step_fn` pair.

Dimension-generic: the same code runs 2D and 3D scenes. Wall and ghost particles are fixed in
the tank frame; the fluid feels the effective gravity g_eff(t) = g - a_tank(t).
"""
from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from . import operators as ops
from . import pressure as ppe
from . import walls as wl
from .coarse_grid import coarse_grid_for
from .config import Solver
from .kernels import ReferenceValues, reference_values
from .list_geometry import ListGeometry
from .neighbors import builder_for
from .params import Fluid
from .scene import Scene
from .surface import closure_share, free_surface
from .surface_tension import make_force


class State(NamedTuple):
    position: jnp.ndarray  # (N, D)
    velocity: jnp.ndarray  # (N, D), relative to the tank
    # (N,) Pa, the pressure the step applied: clamped at 0 with solver.method.clamp_negative_pressure,
    # 0 on dry wall rows; ghosts hold their interpolated value
    pressure: jnp.ndarray
    surface: jnp.ndarray  # (N,) bool, free-surface flags of the last step
    time: jnp.ndarray  # scalar, s
    step: jnp.ndarray  # scalar int32
    # (N,) bool: fluid particles that left the domain (a splash above the head-room): frozen
    # where they last were inside, at rest, and out of every pair, probe and pressure row
    escaped: jnp.ndarray
    # the two-level preconditioner's coarse space (pressure.CoarseSpace: aggregates, the coarse
    # matrix's slab factors, A P), formed at the last neighbour-list rebuild and kept until the
    # next (zero factors: not formed yet); None where the scene's solve is Jacobi alone [choice:
    # docs/method-choices.md, "The coarse matrix between rebuilds", "Coarse matrix by slabs"]
    coarse: ppe.CoarseSpace | None = None


class Diagnostics(NamedTuple):
    """Per-step figures, returned as arrays by the run loop."""

    max_speed: jnp.ndarray  # m/s over fluid particles, after the correction
    courant: jnp.ndarray  # max|u| dt / l0
    cg_iterations: jnp.ndarray
    cg_residual: jnp.ndarray  # true relative residual of the pressure solve
    surface_count: jnp.ndarray  # fluid particles flagged free surface
    finite: jnp.ndarray  # bool: position, velocity and pressure all finite
    escaped: jnp.ndarray  # int32: fluid particles that have left the domain so far (State.escaped)


@dataclasses.dataclass(frozen=True, eq=False)
class Model:
    """Everything static about a scene's step: arrays that never change, the references, and
    the neighbour list's build (its radii and box, `neighbors.builder_for`)."""

    scene: Scene
    fluid: Fluid
    solver: Solver
    dt: float
    density_ref: ReferenceValues
    laplacian_ref: ReferenceValues
    neighbors: ListGeometry
    # extra accelerations: f(position, velocity, pairs, surface, params, model) -> (N, D); the
    # surface-tension slot. A scene without them compiles none of their code.
    forces: tuple = ()
    gravity: float = 9.81  # m/s^2 along -e_last; the case's value (the traced one is Params.gravity)
    # tank acceleration a_tank(t, params) -> (D,); None compiles no motion code.
    tank_acceleration: Callable | None = None
    # dynamic relaxation: the fraction of the fluid velocity removed each step (0: none, and no
    # code). `simulation.settle` uses it to relax a lattice start to hydrostatic equilibrium.
    relaxation: float = 0.0
    # what walls as planes add to a row's sums, tabulated (walls.tables); None: the scene's walls
    # are particles (or it has none), and no plane code is compiled
    wall_tables: wl.Tables | None = None

    @property
    def dimension(self) -> int:
        return self.scene.dimension

    @property
    def terms(self) -> dict:
        """What this model compiled in (written to every output file's /config): a scene
        computes only what it needs, and this says what that was."""
        motion = getattr(self.tank_acceleration, "__self__", None)
        return {"dimension": self.dimension,
                "surface_tension": self.fluid.surface_tension > 0,
                "extra_forces": len(self.forces) - (self.fluid.surface_tension > 0),
                "heave": bool(getattr(motion, "heave", False)),
                "sway": bool(getattr(motion, "sway", False)),
                "motion_history": bool(getattr(motion, "history", False)),
                "tank_motion": self.tank_acceleration is not None,
                "ghost_layers": self.scene.n_particles > self.scene.n_rows,
                "wall_particles": self.scene.n_rows > self.scene.n_fluid,
                "walls": self.scene.walls,
                "wall_slip": bool(self.scene.planes is not None and self.scene.planes.slip),
                "scheme": self.solver.method.scheme,
                "packing": self.scene.packing,
                "surface_virtual": self.solver.virtual_weight,
                "surface_closure": self.solver.closure,
                "surface_virtual_excess": self.solver.virtual_excess,
                "density_deviation": self.solver.deviation,
                "gradient": self.solver.operators.gradient,
                "kernel": self.solver.operators.kernel,
                "precision": self.solver.compile.precision,
                "residual_precision": self.solver.pressure.residual_precision,
                "cpu_ynn_fusions": self.solver.compile.cpu_ynn_fusions,
                "preconditioner": "two-level" if coarse_grid_for(self.scene, self.solver) else "jacobi"}

    @property
    def escape_reach(self) -> float:
        """How far `operators.out_of_reach` moves an escaped particle: the domain's largest extent
        plus the larger kernel radius, so that none of its pairs has weight."""
        extent = float(np.max(np.asarray(self.scene.domain_hi) - np.asarray(self.scene.domain_lo)))
        return extent + max(self.solver.operators.re_density, self.solver.operators.re_laplacian) * self.scene.l0


def make_model(scene: Scene, fluid: Fluid = Fluid(), solver: Solver = Solver(), dt: float = 1e-3,
               forces: Sequence = (), tank_acceleration=None, gravity: float = 9.81) -> Model:
    if not (dt > 0):
        raise ValueError(f"dt: {dt!r} must be a positive number of seconds")
    if "float64" in (solver.compile.precision, solver.pressure.residual_precision):
        jax.config.update("jax_enable_x64", True)
    l0 = scene.l0
    # on the scene's own fluid lattice
    operators = solver.operators
    dref = reference_values(scene.dimension, l0, operators.re_density * l0, operators.kernel, scene.packing)
    lref = reference_values(scene.dimension, l0, operators.re_laplacian * l0, operators.kernel, scene.packing)
    forces = tuple(forces)
    tables = None
    if scene.planes is not None:
        tables = wl.tables(scene.planes, l0, operators.re_density * l0, operators.re_laplacian * l0,
                           operators.kernel)
    if fluid.surface_tension > 0:  # static: a fluid without surface tension compiles none of it
        forces = (make_force(scene, solver, lref, tables), *forces)
    return Model(scene, fluid, solver, float(dt), dref, lref, builder_for(scene, solver), forces, float(gravity),
                 tank_acceleration, wall_tables=tables)


def with_carried(model: Model, state: State) -> State:
    """`state` with the fields `model`'s step carries: a coarse space not formed yet where the
    scene's solve is two-level and the state has none (a state built by hand, or read from a file
    written before it was carried), so that a run's carry keeps one structure from its start."""
    grid = coarse_grid_for(model.scene, model.solver)
    if grid is None or state.coarse is not None:
        return state
    # a batch's state (leading member axis on every field) gets one per member
    return state._replace(coarse=ppe.unformed_space(grid, model.scene.n_rows, coarse_reach(model, grid),
                                                    model.solver.pressure.coarse_correction == "deflation",
                                                    model.solver.dtype, jnp.shape(state.step)))


def coarse_reach(model: Model, grid) -> int:
    """How many cells of `grid` the pressure equation's couplings reach (the Laplacian radius):
    the thickness of the coarse matrix's slabs and of A P's cell-offset layout
    (pressure.coarse_space)."""
    return grid.reach(model.solver.operators.re_laplacian * model.scene.l0)


def stepper(model: Model, batch_axis: str | None = None):
    """Return `(init_fn, step_fn)`.

    init_fn(position=None, velocity=None, pressure=None) -> State
    step_fn(state, neighbors, params) -> (State, neighbors, Diagnostics), `params` a
      `params.Params` of arrays in the solver's precision (`params.as_arrays`)

    `batch_axis`: the name of the `jax.vmap` axis the step runs under in a batch, so that the
    members take the neighbour-list rebuild and the coarse space's forming as one decision
    (each member still gets what it would alone); None for a single run."""
    builder = model.neighbors
    scene, solver, dt = model.scene, model.solver, model.dt
    dtype = solver.dtype
    D, l0 = scene.dimension, scene.l0
    re_d, re_l = solver.operators.re_density * l0, solver.operators.re_laplacian * l0
    n_fluid, n_rows, n = scene.n_fluid, scene.n_rows, scene.n_particles
    # particles are ordered fluid, wall, ghost: rows 0..n_fluid-1 move, rows 0..n_rows-1 are
    # pressure unknowns, ghosts (n_rows..n-1) need no rows of their own
    has_ghosts = n > n_rows
    ghost_source = jnp.asarray(scene.ghost_source[n_rows:])
    dref, lref = model.density_ref, model.laplacian_ref
    gradient = ops.gradient_classic if solver.operators.gradient == "classic" else ops.gradient
    corrected = solver.operators.gradient == "corrected"
    coefficient = 2.0 * D / (lref.n0 * lref.lam)  # the Laplacian's constant (eq. 7)
    p_ref = model.fluid.density * l0**2 / dt**2  # pressure scale of the non-dimensional solve
    coarse = coarse_grid_for(scene, solver)
    reach = None if coarse is None else coarse_reach(model, coarse)
    deflation = solver.pressure.coarse_correction == "deflation"
    accumulate = jnp.float64 if solver.pressure.residual_precision == "float64" else None
    planes, tables = scene.planes, model.wall_tables
    lap_coefficient = 2.0 * D / (lref.n0 * lref.lam)  # eq. 7's, for the viscous term's wall part

    def beyond(position):
        """What the walls as planes add to the fluid rows' sums at `position`; None: no planes."""
        return None if tables is None else wl.wall_sums(position[:n_fluid], planes, tables, dtype)

    def wall_gradient(p, walls, fluid_pairs, correction, g_eff, rho):
        """The walls' part of the fluid rows' pressure gradient, the region holding
        p_w = p_i + rho g_eff . r: D/n0 A_i (2 p_i G + rho H g_eff) for eq. 5 (A = I uncorrected);
        (p_i - p_min,i) G + rho H g_eff for the classic form."""
        p_i = p[:n_fluid]
        hydrostatic = rho * ops.apply_matrix(walls.moment, g_eff)
        if solver.operators.gradient == "classic":
            pj = ops.gather(p, fluid_pairs.index)
            p_min = jnp.minimum(p_i, jnp.min(jnp.where(fluid_pairs.w_density > 0, pj, jnp.inf), axis=1))
            return D / dref.n0 * ((p_i - p_min)[:, None] * walls.gradient + hydrostatic)
        total = 2.0 * p_i[:, None] * walls.gradient + hydrostatic
        if correction is not None:
            total = ops.apply_matrix(correction[:n_fluid], total)
        return D / dref.n0 * total

    def init_fn(position=None, velocity=None, pressure=None) -> State:
        # `pressure`: the last pressure (a settled state's), which a step that reads it
        # (Solver.reads_last_pressure) needs and every step's solve takes as its warm start
        r = jnp.asarray(scene.position if position is None else position, dtype)
        u = jnp.zeros_like(r) if velocity is None else jnp.asarray(velocity, dtype)
        n = r.shape[0]
        p = jnp.zeros(n, dtype) if pressure is None else jnp.asarray(pressure, dtype)
        return with_carried(model, State(r, u, p, jnp.zeros(n, bool), jnp.asarray(0.0, dtype),
                                         jnp.asarray(0, jnp.int32), jnp.zeros(n, bool)))

    def coarse_space(system, rebuilt, previous):
        """The coarse space the solve uses: `previous`, formed afresh where the neighbour list
        was rebuilt this step or none was formed yet (valid factors have a positive diagonal).
        A batch (`batch_axis`) asks once whether any member needs it, as the
        list's update does, so that a step in which no member needs it forms none; each member
        still takes the one it would take alone."""
        fresh = rebuilt | ~(previous.inverse[0, 0, 0] > 0)
        form = lambda: ppe.coarse_space(lax.stop_gradient(system), coarse, reach, deflation)
        if batch_axis is None:
            return lax.cond(fresh, form, lambda: previous)
        any_member = lax.psum(fresh.astype(jnp.int32), batch_axis) > 0
        pick = lambda: jax.tree_util.tree_map(lambda a, b: jnp.where(fresh, a, b), form(), previous)
        return lax.cond(any_member, pick, lambda: previous)

    def effective_gravity(t, params):
        """g_eff = g - a_tank(t): gravity along -e_last, less the tank's acceleration."""
        g = jnp.zeros(D, dtype).at[-1].set(-params.gravity)
        if model.tank_acceleration is not None:
            g = g - model.tank_acceleration(t, params)
        return g

    def step_fn(state: State, neighbors, params):
        state = with_carried(model, state)
        r, u = state.position, state.velocity
        active = ~state.escaped
        listed_at = neighbors.reference_position
        t = state.step.astype(dtype) * dt  # not an accumulated sum: exact restarts, no drift
        rho = params.density
        g_eff = effective_gravity(t, params)

        # 1. explicit part at r^n: viscosity, body force, extra forces (fluid rows only). The list's
        # leading `laplacian_slots` hold every pair within the Laplacian radius at the positions it
        # was last updated at (cell_list.py): updated here at r^n, and below at r*
        with jax.named_scope("neighbour_update"):
            neighbors = builder.update(r, neighbors, batch_axis)
            laplacian_slots = neighbors.laplacian_slots
        with jax.named_scope("explicit_forces"):
            p_n = ops.pairs(ops.out_of_reach(r, active, model.escape_reach), neighbors.idx[:n_fluid, :laplacian_slots],
                            l0, re_d, re_l, solver.operators.kernel)
            viscous = ops.laplacian(u, p_n, lref, D)
            if tables is not None:
                # the wall's mirror velocity: -u (no slip), or u less twice its normal part (slip)
                walls_n = beyond(r)
                share = walls_n.normal_laplacian if planes.slip else walls_n.laplacian[:, None]
                viscous = viscous - lap_coefficient * 2.0 * share * u[:n_fluid]
            acc = params.viscosity * viscous + g_eff
            for force in model.forces:
                acc = acc + force(r, u, p_n, state.surface, params, model)
        u_star = u.at[:n_fluid].add(dt * jnp.where(active[:n_fluid, None], acc, 0.0))
        r_star = r + dt * u_star

        # 2. number density and free surface at r*, for fluid and wall rows
        with jax.named_scope("neighbour_update"):
            neighbors = builder.update(r_star, neighbors, batch_axis)
        # an escaped particle has no pairs: its row is a lone surface row, p = 0 (eq. 13)
        with jax.named_scope("number_density_and_surface"):
            reached = ops.out_of_reach(r_star, active, model.escape_reach)
            pr = ops.pairs(reached, neighbors.idx[:n_rows, :laplacian_slots], l0, re_d, re_l, solver.operators.kernel)
            # the operators at the density radius read only the slots that can hold its pairs, and
            # their pairs are formed on their own: as a slice of `pr` they made XLA write every pair
            # array at all the Laplacian slots
            pd = ops.pairs(reached, neighbors.idx[:n_rows, :neighbors.density_slots], l0, re_d, re_l, solver.operators.kernel)
            n_star = ops.number_density(pd.w_density)
            walls = beyond(r_star)
            if walls is not None:
                n_star = n_star + walls.density
            density_ratio = n_star / dref.n0
            surface = free_surface(density_ratio, ops.surface_asymmetry(pd, dref, D, None if walls is None else walls.surface),
                                   True, solver, dref.surface_asymmetry)

        # 3. pressure equation (eq. 8), mixed source; a surface row's density term is zero (by its
        # share of surface, below)
        # the corrective matrix of every row (ghosts, which have no rows, take the identity); the
        # divergence and the gradient use the same one, so the gradient stays the divergence's
        # adjoint, as eq. 5 is eq. 6's
        with jax.named_scope("source"):
            correction = None
            if corrected:
                moment = ops.correction_matrix(pd, dref, D)
                if walls is not None:
                    moment = moment + D / dref.n0 * walls.moment
                correction = ops.corrective_inverse(moment, solver.operators.correction_det_low,
                                                    solver.operators.correction_det_high)
                if has_ghosts:
                    correction = jnp.concatenate([correction, jnp.broadcast_to(jnp.eye(D, dtype=dtype), (n - n_rows, D, D))])
            div = ops.divergence(u_star, pd, dref, D, correction)
            if walls is not None:
                # the wall holds u* less wl.NORMAL_REFLECTION times the row's physical normal
                # velocity: still water (u = 0) sources nothing, a row moving into the wall is
                # compressed against it [choice: docs/method-choices.md, "Walls as planes"]
                toward = walls.gradient if correction is None else ops.apply_matrix(correction[:n_fluid], walls.gradient)
                div = div - wl.NORMAL_REFLECTION * D / dref.n0 * jnp.sum(u[:n_fluid] * toward, axis=-1)
            # the share of each row closed as free surface: its flag, or a continuous ramp in n/n0
            share = closure_share(density_ratio, surface, solver)
            deviation = (1.0 - share) * (n_star - dref.n0) / dref.n0
            if solver.deviation == "compression":
                deviation = jnp.maximum(deviation, 0.0)
            source = (1.0 - solver.method.gamma) * rho / dt * div - solver.method.gamma * rho / dt**2 * deviation
        # a wall row with no fluid particle within the Laplacian radius is dry: held at the
        # atmosphere instead of solved for, so a dry wall reads 0 and its density deficit (a
        # corner's lattice is not full) sources no suction that its wet neighbours would feel
        with jax.named_scope("assembly"):
            dry = ppe.dry_wall_rows(pr.index, pr.w_laplacian, n_fluid) if n_rows > n_fluid else None
            n_lap = ops.number_density(pr.w_laplacian)
            if walls is not None:
                n_lap = n_lap + walls.laplacian
            aggregate = None if coarse is None else coarse.aggregate(r_star[:n_rows])
            system = ppe.assemble(pr.index, pr.w_laplacian, share, n_lap, lref.n0, aggregate, dry,
                                  solver.virtual_weight)
            b = -source / coefficient / p_ref
            if walls is not None:
                # the wall's pressure is the row's, extended hydrostatically (dp/dn = rho g_eff . n):
                # its part of the Laplacian, rho g_eff . sum r Wl, is known and goes to the right
                b = b + rho * jnp.sum(walls.first * g_eff, axis=-1) / p_ref
            x0 = state.pressure[:n_rows] / p_ref
            if solver.reads_last_pressure:
                # the virtual particles beyond the first weight hold the row's last pressure, not the
                # atmosphere: (w - 1) v_i (p_i - p_i^n) on the left, so their part of the diagonal
                # moves p_i^n to the right side; a steady pressure is eq. 13's with weight 1
                b = b + (solver.virtual_weight - 1.0) * share * ppe.missing_neighbours(n_lap, lref.n0) * x0
            if dry is not None:
                b, x0 = jnp.where(dry, 0.0, b), jnp.where(dry, 0.0, x0)
        with jax.named_scope("coarse_space"):
            space = None
            if coarse is not None:
                rebuilt = jnp.any(neighbors.reference_position != listed_at)
                space = coarse_space(system, rebuilt, state.coarse)
        with jax.named_scope("pressure_solve"):
            p_hat, info = ppe.solve(system, b, x0, solver.pressure.cg_tol, solver.pressure.cg_maxiter,
                                    0 if coarse is None else coarse.size, accumulate, space)
            if dry is not None:  # exactly: the coarse correction may leave round-off on held rows
                p_hat = jnp.where(dry, 0.0, p_hat)
        p = p_hat * p_ref

        # ghosts take the pressure of their wall particle (section 1.6)
        if has_ghosts:
            p_ghost = p[ghost_source]
            if solver.method.ghost_pressure == "hydrostatic":
                p_ghost = p_ghost + rho * jnp.sum((r_star[n_rows:] - r_star[ghost_source]) * g_eff, axis=-1)
            if dry is not None:
                p_ghost = jnp.where(dry[ghost_source], 0.0, p_ghost)
            p = jnp.concatenate([p, p_ghost])

        # 4. correction of the fluid rows by the pressure the step applies; that pressure is
        # also what the state carries (probes, frames, the next solve's start)
        with jax.named_scope("correction"):
            if solver.method.clamp_negative_pressure:
                p = jnp.maximum(p, 0.0)
            grad_p = (ops.gradient(p, ops.rows(pd, n_fluid), dref, D, correction) if corrected
                      else gradient(p, ops.rows(pd, n_fluid), dref, D))
            if walls is not None:
                grad_p = grad_p + wall_gradient(p, walls, ops.rows(pd, n_fluid), correction, g_eff, rho)
            u_new = u_star.at[:n_fluid].add(-dt / rho * grad_p)
            if model.relaxation:
                u_new = u_new * (1.0 - model.relaxation)
            r_new = r_star + dt * (u_new - u_star)
            # a fluid particle leaving the domain is frozen at its last position inside: the cell
            # list covers only the domain, and a thrown droplet says nothing about the tank's flow
            fluid = jnp.arange(n) < n_fluid
            leaving = fluid & active & ~builder.inside_domain(r_new, jnp)
            escaped = state.escaped | leaving
            r_new = jnp.where(escaped[:, None], r, r_new)
            u_new = jnp.where(escaped[:, None], 0.0, u_new)
            if planes is not None:
                r_new, u_new = wl.keep_inside(r_new, u_new, planes, 0.0)

        speed = jnp.sqrt(jnp.max(jnp.sum(u_new[:n_fluid] ** 2, axis=-1)))
        finite = jnp.all(jnp.isfinite(r_new)) & jnp.all(jnp.isfinite(u_new)) & jnp.all(jnp.isfinite(p))
        surface_all = jnp.zeros(n, bool).at[:n_rows].set(surface)
        diag = Diagnostics(speed, speed * dt / l0, info.iterations, info.residual,
                           jnp.sum(surface[:n_fluid] & active[:n_fluid]).astype(jnp.int32), finite,
                           jnp.sum(escaped).astype(jnp.int32))
        new = State(r_new, u_new, p, surface_all, (state.step + 1).astype(dtype) * dt, state.step + 1, escaped,
                    space)
        return new, neighbors, diag

    return init_fn, step_fn
