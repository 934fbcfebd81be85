"""The solver's static choices (`Solver`): resolved at trace time, so changing one recompiles.
The traced physical values (which may be vmapped or differentiated) are `params.Params`."""
from __future__ import annotations

import dataclasses

from .kernels import KERNELS
from .lattice import PACKINGS as LATTICES

GRADIENTS = ("symmetric", "classic", "corrected")
PRECISIONS = ("float32", "float64")
GHOST_PRESSURES = ("hydrostatic", "copy")
PRECONDITIONERS = ("auto", "two-level", "jacobi")
COARSE_CORRECTIONS = ("deflation", "additive")
NEIGHBOR_LISTS = ("sorted", "jax-md")
RESIDUAL_PRECISIONS = ("working", "float64")
SCHEMES = ("stable", "paper")
PACKINGS = ("auto", *LATTICES)
SURFACE_CLOSURES = ("auto", "flag", "ramp")
SURFACE_VIRTUAL_EXCESS = ("auto", "atmosphere", "last_pressure")
DENSITY_DEVIATIONS = ("auto", "signed", "compression")
# what each scheme's fields left at "auto" (surface_virtual: 0) resolve to
SCHEME_DEFAULTS = {
    "stable": {"surface_closure": "ramp", "surface_virtual": 4.0, "surface_virtual_excess": "last_pressure",
               "density_deviation": "signed"},
    "paper": {"surface_closure": "flag", "surface_virtual": 1.0, "surface_virtual_excess": "atmosphere",
              "density_deviation": "signed"},
}


def _positive(name, value):
    if not (isinstance(value, (int, float)) and value > 0):
        raise ValueError(f"{name}: {value!r} must be a positive number")


@dataclasses.dataclass(frozen=True)
class Solver:
    """Static solver choices; changing one recompiles.

    Radii are in units of l0. `cg_tol` is the relative residual ||b - A p|| / ||b|| the
    pressure solve must reach. In float32 the solve cannot go below a floor of a few 1e-6 on
    large systems (the float32 rounding of the exact solution sits there: 2.3e-6 at 4,772
    unknowns, benchmarks/results/float32_floor.md) unless `residual_precision` is "float64".
    """

    # "stable" (the default): a 2D fluid packed hexagonally, surface rows closed by a ramp in
    # n/n0 and eq. 13's virtual particles weighted by `surface_virtual` = 4, the excess over 1
    # holding the row's last pressure (`surface_virtual_excess`), the step whose 2D still water
    # is linearly stable and quiet (in 3D the cubic lattice with the same closure: its slow
    # modes remain, and the fcc packing, offered, does not remove them); "paper": the square
    # lattice and eqs. 10-13 as written [choice: docs/method-choices.md, "The stable scheme as
    # the default"]. `packing` and the fields of SCHEME_DEFAULTS left at their defaults follow
    # the scheme.
    scheme: str = "stable"
    packing: str = "auto"  # the fluid's lattice: "square", "hexagonal" (2D), "fcc" (3D), or the scheme's
    surface_virtual: float = 0.0  # weight of eq. 13's virtual particles; 0: the scheme's
    # how much of a row is closed as free surface (eq. 13's virtual particles, no density source):
    # "flag": all of a flagged row (eqs. 10-11), none of another; "ramp": the share
    # (surface_high - n/n0) / (surface_high - surface_low) clipped to [0, 1], continuous in the
    # positions (surface.closure_share); "auto": the scheme's (stable: ramp, paper: flag)
    surface_closure: str = "auto"
    # the pressure held by the virtual particles of eq. 13 beyond the first weight: "atmosphere"
    # (p = 0: a weight above 1 pulls a surface row toward the atmosphere, which damps waves);
    # "last_pressure" (the row's pressure of the last step: the excess weight resists only a
    # change of the row's pressure, the period-2 loop, and a steady pressure is eq. 13's with
    # weight 1); "auto": the scheme's (stable: last_pressure, paper: atmosphere)
    surface_virtual_excess: str = "auto"
    gamma: float = 0.01  # eq. 8 mixing of the density-deviation source
    # which density deviation (n* - n0) / n0 sources pressure (eq. 8's second term): "signed" (as
    # written: a compression pushes particles apart, an expansion pulls them together);
    # "compression" (only n* > n0: a row below a thinning surface layer, whose neighbourhood
    # lacks particles by the surface's geometry, sources no suction); "auto": the scheme's
    density_deviation: str = "auto"
    cg_tol: float = 1e-5
    cg_maxiter: int = 1000
    # "float64" in a float32 run: mixed-precision iterative refinement, the CG iterations stay
    # float32 while the residual they correct and the accumulated pressure are float64, so any
    # cg_tol is reachable; the pressure the step uses is that solution rounded to float32
    # [choice: benchmarks/solver_speed.py]. "working": all in the run's precision.
    residual_precision: str = "working"
    # "two-level": Jacobi plus a coarse-grid correction on aggregates (cells of about
    # `coarse_unknowns` unknowns, at most `coarse_max_cells`); "jacobi" alone; "auto": two-level
    # when the domain is at least `coarse_from` spacings wide (where Jacobi's iteration count,
    # which grows with that width, makes it pay), else Jacobi [choice: benchmarks/solver_speed.py]
    preconditioner: str = "auto"
    coarse_from: float = 80.0
    # formed at each neighbour-list rebuild, not each solve (step.State.coarse), and factored by
    # slabs (pressure.coarse_factor, work in proportion to the cells), so the cells keep about
    # `coarse_unknowns` unknowns up to large N: CG's iterations stay nearly flat in N. Cells are
    # no narrower than the Laplacian radius (which in 3D binds before 8 unknowns a cell)
    # [choice: docs/method-choices.md, "Coarse matrix by slabs", "Finer coarse cells"]
    coarse_unknowns: float = 8.0
    coarse_max_cells: int = 16384
    # at most this many cells across the grid's first axis (a slab's face): bounds the slab
    # factors' cost in 3D (a 2D grid meets it only 256 cells high: about 80,000 cells in the
    # 2D tanks' proportions)
    coarse_face_cells: int = 256
    # how the two-level coarse part meets Jacobi: "deflation" (coarse first, Jacobi on what it
    # left, balanced to stay symmetric: a third fewer CG iterations, each with a second coarse
    # product) or "additive" (their sum, the earlier default) [choice: docs/method-choices.md,
    # "Deflation"]
    coarse_correction: str = "deflation"
    re_density: float = 2.1  # number density, gradient, surface detection
    re_laplacian: float = 4.01  # Laplacian (pressure equation, viscosity)
    kernel: str = "improved"  # eq. 3, or "classic" re/r - 1
    # "corrected": the paper's symmetric form with the corrective matrix M^-1 in the divergence
    # and in the gradient (its adjoint), or the uncorrected "symmetric" (p_j + p_i) of eq. 5, or
    # "classic" (p_j - p_min) [choice: docs/method-choices.md, "The corrective matrix"]
    gradient: str = "corrected"
    # the correction applies in full where det M >= correction_det_high and fades out (smoothstep)
    # to none at correction_det_low (a full neighbourhood has det M = 1, a flat free surface 0.5)
    correction_det_low: float = 0.7
    correction_det_high: float = 0.9
    clamp_negative_pressure: bool = True  # [choice] negative pressure is applied, carried and written as 0
    ghost_pressure: str = "hydrostatic"  # [choice] p_ghost = p_wall + rho g_eff . (r_ghost - r_wall)
    surface_low: float = 0.8  # eq. 10: n/n0 below this is surface
    surface_high: float = 0.97  # eq. 10: n/n0 above this is interior
    surface_alpha: float = 0.9  # eq. 11: |F| > alpha |F|0 is surface
    courant_max: float = 0.2  # stop when max|u| dt / l0 passes this
    max_escaped: float = 0.01  # fraction of the fluid particles that may leave the domain before a run stops
    neighbor_skin: float = 0.5  # neighbour-list skin, units of l0 (rebuild when a particle moved skin/2)
    capacity_multiplier: float = 1.25  # neighbour capacity over the count at allocation
    # "sorted": the sorted cell-list build (jaxmps/cell_list.py); "jax-md": jax-md's Dense list
    # [choice: benchmarks/results/neighbor_build.md]
    neighbor_list: str = "sorted"
    precision: str = "float32"
    # XLA's YNNPACK fusions in CPU compiles: much slower on the 2D step's short-row reductions and
    # on the neighbour rebuild, about even on a 3D step without one [choice: jaxmps/compile.py]
    cpu_ynn_fusions: bool = False

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise ValueError(f"solver.scheme: {self.scheme!r} is not one of {SCHEMES}")
        if not (isinstance(self.surface_virtual, (int, float)) and (self.surface_virtual == 0 or self.surface_virtual >= 1)):
            raise ValueError(f"solver.surface_virtual: {self.surface_virtual!r} must be a number >= 1 "
                             "(1: eq. 13 as written) or 0 (the scheme's)")
        for f in ("cg_tol", "coarse_from", "coarse_unknowns", "re_density", "re_laplacian", "courant_max", "neighbor_skin", "capacity_multiplier"):
            _positive(f"solver.{f}", getattr(self, f))
        if not (isinstance(self.max_escaped, (int, float)) and 0.0 <= self.max_escaped <= 1.0):
            raise ValueError(f"solver.max_escaped: {self.max_escaped!r} must be a fraction in [0, 1]")
        if not (0.0 <= self.gamma <= 1.0):
            raise ValueError(f"solver.gamma: {self.gamma!r} must lie in [0, 1]")
        if not isinstance(self.cpu_ynn_fusions, bool):
            raise ValueError(f"solver.cpu_ynn_fusions: {self.cpu_ynn_fusions!r} must be True or False")
        if not (isinstance(self.cg_maxiter, int) and self.cg_maxiter >= 1):
            raise ValueError(f"solver.cg_maxiter: {self.cg_maxiter!r} must be an integer >= 1")
        if not (isinstance(self.coarse_face_cells, int) and 1 <= self.coarse_face_cells <= 4096):
            raise ValueError(f"solver.coarse_face_cells: {self.coarse_face_cells!r} must be an integer in [1, 4096] "
                             "(each slab's factors cost its cells cubed to form at each neighbour-list rebuild)")
        if not (isinstance(self.coarse_max_cells, int) and 1 <= self.coarse_max_cells <= 262144):
            raise ValueError(f"solver.coarse_max_cells: {self.coarse_max_cells!r} must be an integer in [1, 262144] "
                             "(the coarse factors hold 2 x cells x cells-a-slab numbers, formed at each "
                             "neighbour-list rebuild)")
        for f, allowed in (("kernel", KERNELS), ("gradient", GRADIENTS), ("precision", PRECISIONS),
                           ("preconditioner", PRECONDITIONERS), ("coarse_correction", COARSE_CORRECTIONS),
                           ("residual_precision", RESIDUAL_PRECISIONS),
                           ("ghost_pressure", GHOST_PRESSURES), ("neighbor_list", NEIGHBOR_LISTS),
                           ("packing", PACKINGS), ("surface_closure", SURFACE_CLOSURES),
                           ("surface_virtual_excess", SURFACE_VIRTUAL_EXCESS),
                           ("density_deviation", DENSITY_DEVIATIONS)):
            if getattr(self, f) not in allowed:
                raise ValueError(f"solver.{f}: {getattr(self, f)!r} is not one of {allowed}")
        if self.re_density < 1.0 or self.re_laplacian < 1.0:
            raise ValueError("solver.re_density / re_laplacian: radii below 1 l0 have no neighbours")
        if not (0.0 < self.correction_det_low < self.correction_det_high):
            raise ValueError(f"solver.correction_det_low/high: need 0 < {self.correction_det_low} < "
                             f"{self.correction_det_high}")
        if not (0 < self.surface_low <= self.surface_high <= 1.0):
            raise ValueError(f"solver.surface_low/high: need 0 < {self.surface_low} <= {self.surface_high} <= 1")

    def fluid_packing(self, dimension: int) -> str:
        """The fluid lattice of a scene of this dimension: the stable scheme packs 2D fluid
        hexagonally; 3D and the paper's scheme use the square (cubic) one. (The 3D fcc packing
        keeps the step's slow modes and, in a small tank, loses a third of the water to the
        gaps at the side walls: docs/method-choices.md, "3D: the fcc packing".)"""
        if self.packing != "auto":
            return self.packing
        return "hexagonal" if self.scheme == "stable" and dimension == 2 else "square"

    def _scheme_default(self, field: str, auto):
        """A field's own value, or the scheme's where it is left at `auto` (SCHEME_DEFAULTS)."""
        value = getattr(self, field)
        return SCHEME_DEFAULTS[self.scheme][field] if value == auto else value

    @property
    def closure(self) -> str:
        """How surface rows are closed: "flag" (eqs. 10-13 as written) or "ramp"."""
        return self._scheme_default("surface_closure", "auto")

    @property
    def virtual_weight(self) -> float:
        """The weight of eq. 13's virtual particles in a surface row."""
        return float(self._scheme_default("surface_virtual", 0))

    @property
    def virtual_excess(self) -> str:
        """What the virtual particles beyond the first weight hold: "atmosphere" or "last_pressure"."""
        return self._scheme_default("surface_virtual_excess", "auto")

    @property
    def deviation(self) -> str:
        """Which density deviation sources pressure: "signed" (eq. 8) or "compression"."""
        return self._scheme_default("density_deviation", "auto")

    @property
    def reads_last_pressure(self) -> bool:
        """Whether a step reads the pressure of the last one beyond the solve's start (the excess
        virtual particles at the last pressure): that pressure is then part of the dynamical state."""
        return self.virtual_excess == "last_pressure" and self.virtual_weight > 1

    def two_level(self, width_in_spacings: float) -> bool:
        """Whether a domain this many spacings wide (its largest extent / l0) gets the two-level
        preconditioner."""
        if self.preconditioner == "auto":
            return width_in_spacings >= self.coarse_from
        return self.preconditioner == "two-level"

    @property
    def dtype(self):
        import jax.numpy as jnp
        return jnp.float64 if self.precision == "float64" else jnp.float32
