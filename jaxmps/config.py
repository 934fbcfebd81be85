"""The solver's static choices, in groups: resolved at trace time, so changing one recompiles.
The traced physical values (which may be vmapped or differentiated) are `params.Params`.

    Solver(pressure=PressureSolve(cg_tol=1e-7), compile=Compile(precision="float64"))
    Solver().replace(cg_tol=1e-7, precision="float64")      # the same, by field name

`None` in a field means "the scheme's value" (SCHEME_DEFAULTS). Every field's meaning, unit and
default is in docs/case-files.md; a case file writes them in [solver.<group>] tables (the flat
[solver] keys of older files are read too: each field name belongs to one group).
"""
from __future__ import annotations

import dataclasses

from .kernels import KERNELS
from .lattice import PACKINGS

SCHEMES = ("stable", "paper")
GRADIENTS = ("symmetric", "classic", "corrected")
PRECISIONS = ("float32", "float64")
GHOST_PRESSURES = ("hydrostatic", "copy")
PRECONDITIONERS = ("auto", "two-level", "jacobi")
COARSE_CORRECTIONS = ("deflation", "additive")
NEIGHBOR_LISTS = ("sorted", "jax-md")
RESIDUAL_PRECISIONS = ("working", "float64")
SURFACE_CLOSURES = ("flag", "ramp")
SURFACE_VIRTUAL_EXCESS = ("atmosphere", "last_pressure")
DENSITY_DEVIATIONS = ("signed", "compression")
# what each scheme's fields left at None resolve to [choice: docs/method-choices.md, "The stable scheme"]
SCHEME_DEFAULTS = {
    "stable": {"surface_closure": "ramp", "surface_virtual": 4.0, "surface_virtual_excess": "last_pressure",
               "density_deviation": "signed"},
    "paper": {"surface_closure": "flag", "surface_virtual": 1.0, "surface_virtual_excess": "atmosphere",
              "density_deviation": "signed"},
}


def _number(name, value, low=None, high=None, strict_low=False, integer=False):
    """Raise a ValueError naming the case key (`name`: "group.field"), the value and the range."""
    kind = int if integer else (int, float)
    ok = isinstance(value, kind) and not isinstance(value, bool)
    ok = ok and (low is None or (value > low if strict_low else value >= low)) and (high is None or value <= high)
    if not ok:
        bound = " and ".join(b for b in (None if low is None else f"{'>' if strict_low else '>='} {low:g}",
                                         None if high is None else f"<= {high:g}") if b)
        raise ValueError(f"solver.{name}: {value!r} must be {'an integer' if integer else 'a number'}"
                         f"{' ' + bound if bound else ''}")


def _one_of(name, value, allowed, optional=False):
    if not ((optional and value is None) or value in allowed):
        raise ValueError(f"solver.{name}: {value!r} is not one of {allowed}"
                         + (" (or auto / None: the scheme's)" if optional else ""))


@dataclasses.dataclass(frozen=True)
class Method:
    """The scheme and its free-surface treatment (eqs. 8, 10-13)."""

    scheme: str = "stable"  # "stable" (the default) or "paper" (eqs. 10-13 as written, square lattice)
    packing: str | None = None  # the fluid's lattice: square, hexagonal (2D), fcc (3D); None: the scheme's
    surface_virtual: float | None = None  # weight of eq. 13's virtual particles (>= 1)
    surface_closure: str | None = None  # "flag" or "ramp" (continuous in n/n0)
    surface_virtual_excess: str | None = None  # "atmosphere" or "last_pressure"
    density_deviation: str | None = None  # "signed" (eq. 8) or "compression"
    gamma: float = 0.01  # eq. 8 mixing of the density-deviation source
    surface_low: float = 0.8  # eq. 10: n/n0 below this is surface
    surface_high: float = 0.97  # eq. 10: n/n0 above this is interior
    surface_alpha: float = 0.9  # eq. 11: |F| > alpha |F|0 is surface
    clamp_negative_pressure: bool = True  # negative pressure is applied, carried and written as 0
    ghost_pressure: str = "hydrostatic"  # p_ghost = p_wall + rho g_eff . (r_ghost - r_wall), or "copy"

    def __post_init__(self):
        _one_of("method.scheme", self.scheme, SCHEMES)
        _one_of("method.packing", self.packing, PACKINGS, optional=True)
        if self.surface_virtual is not None:
            _number("method.surface_virtual", self.surface_virtual, low=1.0)
        _one_of("method.surface_closure", self.surface_closure, SURFACE_CLOSURES, optional=True)
        _one_of("method.surface_virtual_excess", self.surface_virtual_excess, SURFACE_VIRTUAL_EXCESS, optional=True)
        _one_of("method.density_deviation", self.density_deviation, DENSITY_DEVIATIONS, optional=True)
        _number("method.gamma", self.gamma, 0.0, 1.0)
        _one_of("method.ghost_pressure", self.ghost_pressure, GHOST_PRESSURES)
        if not (0 < self.surface_low <= self.surface_high <= 1.0):
            raise ValueError(f"solver.method.surface_low/high: need 0 < {self.surface_low} <= {self.surface_high} <= 1")
        _number("method.surface_alpha", self.surface_alpha, 0.0, strict_low=True)
        if not isinstance(self.clamp_negative_pressure, bool):
            raise ValueError(f"solver.method.clamp_negative_pressure: {self.clamp_negative_pressure!r} must be true or false")


@dataclasses.dataclass(frozen=True)
class Operators:
    """The MPS operators: kernel, radii (units of l0) and the gradient's correction."""

    kernel: str = "improved"  # eq. 3, or "classic" re/r - 1
    re_density: float = 2.1  # number density, gradient, surface detection
    re_laplacian: float = 4.01  # Laplacian (pressure equation, viscosity)
    gradient: str = "corrected"  # "corrected" (M^-1 in eqs. 5-6), "symmetric" (eq. 5) or "classic"
    correction_det_low: float = 0.7  # the correction fades out below det M = this ...
    correction_det_high: float = 0.9  # ... and applies in full above this

    def __post_init__(self):
        _one_of("operators.kernel", self.kernel, KERNELS)
        _one_of("operators.gradient", self.gradient, GRADIENTS)
        for f in ("re_density", "re_laplacian"):
            _number("operators." + f, getattr(self, f), 1.0)
        if not (0.0 < self.correction_det_low < self.correction_det_high):
            raise ValueError(f"solver.operators.correction_det_low/high: need 0 < {self.correction_det_low} < "
                             f"{self.correction_det_high}")


@dataclasses.dataclass(frozen=True)
class PressureSolve:
    """The pressure solve: preconditioned CG to a relative residual, Jacobi or two-level."""

    cg_tol: float = 1e-5  # ||b - A p|| / ||b|| to reach (float32's floor: residual_precision)
    cg_maxiter: int = 1000
    residual_precision: str = "working"  # or "float64": float32 CG, float64 residual and solution
    preconditioner: str = "auto"  # "two-level", "jacobi", or "auto": two-level from coarse_from on
    coarse_from: float = 80.0  # spacings across the domain's largest extent
    coarse_unknowns: float = 8.0  # unknowns a coarse cell, on average (cells no narrower than re_laplacian)
    coarse_max_cells: int = 16384
    coarse_face_cells: int = 256  # most cells across the grid's first axis (a slab's face)
    coarse_correction: str = "deflation"  # or "additive"

    def __post_init__(self):
        _number("pressure.cg_tol", self.cg_tol, 0.0, strict_low=True)
        _number("pressure.cg_maxiter", self.cg_maxiter, 1, integer=True)
        _one_of("pressure.residual_precision", self.residual_precision, RESIDUAL_PRECISIONS)
        _one_of("pressure.preconditioner", self.preconditioner, PRECONDITIONERS)
        _one_of("pressure.coarse_correction", self.coarse_correction, COARSE_CORRECTIONS)
        for f in ("coarse_from", "coarse_unknowns"):
            _number("pressure." + f, getattr(self, f), 0.0, strict_low=True)
        if not (isinstance(self.coarse_face_cells, int) and 1 <= self.coarse_face_cells <= 4096):
            raise ValueError(f"solver.pressure.coarse_face_cells: {self.coarse_face_cells!r} must be an integer in [1, 4096] "
                             "(each slab's factors cost its cells cubed to form at each neighbour-list rebuild)")
        if not (isinstance(self.coarse_max_cells, int) and 1 <= self.coarse_max_cells <= 262144):
            raise ValueError(f"solver.pressure.coarse_max_cells: {self.coarse_max_cells!r} must be an integer in [1, 262144] "
                             "(the coarse factors hold 2 x cells x cells-a-slab numbers, formed at each "
                             "neighbour-list rebuild)")


@dataclasses.dataclass(frozen=True)
class Neighbours:
    """The neighbour list: its build, skin (units of l0) and capacity."""

    neighbor_list: str = "sorted"  # the sorted cell list (cell_list.py) or "jax-md"
    neighbor_skin: float = 0.5  # rebuild when a particle moved half of it
    capacity_multiplier: float = 1.25  # capacity over the count at allocation

    def __post_init__(self):
        _one_of("neighbors.neighbor_list", self.neighbor_list, NEIGHBOR_LISTS)
        for f in ("neighbor_skin", "capacity_multiplier"):
            _number("neighbors." + f, getattr(self, f), 0.0, strict_low=True)


@dataclasses.dataclass(frozen=True)
class Checks:
    """What stops a run (checked every step inside the scan: checks.py)."""

    courant_max: float = 0.2  # max|u| dt / l0
    max_escaped: float = 0.01  # fraction of the fluid that may leave the domain

    def __post_init__(self):
        _number("checks.courant_max", self.courant_max, 0.0, strict_low=True)
        _number("checks.max_escaped", self.max_escaped, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Compile:
    """Precision and compile options."""

    precision: str = "float32"  # or "float64" (turns on jax_enable_x64)
    cpu_ynn_fusions: bool = False  # XLA's YNNPACK fusions in CPU compiles [choice: jaxmps/compile.py]

    def __post_init__(self):
        _one_of("compile.precision", self.precision, PRECISIONS)
        if not isinstance(self.cpu_ynn_fusions, bool):
            raise ValueError(f"solver.compile.cpu_ynn_fusions: {self.cpu_ynn_fusions!r} must be True or False")


GROUPS = {"method": Method, "operators": Operators, "pressure": PressureSolve, "neighbors": Neighbours,
          "checks": Checks, "compile": Compile}
GROUP_OF = {f.name: group for group, cls in GROUPS.items() for f in dataclasses.fields(cls)}  # field -> group


@dataclasses.dataclass(frozen=True)
class Solver:
    """Static solver choices, in groups; changing one recompiles."""

    method: Method = Method()
    operators: Operators = Operators()
    pressure: PressureSolve = PressureSolve()
    neighbors: Neighbours = Neighbours()
    checks: Checks = Checks()
    compile: Compile = Compile()

    def __post_init__(self):
        for group, cls in GROUPS.items():
            if not isinstance(getattr(self, group), cls):
                raise ValueError(f"solver.{group}: {getattr(self, group)!r} must be a {cls.__name__}")

    def replace(self, **fields) -> "Solver":
        """A copy with fields changed by name (`cg_tol=1e-7`) or group (`pressure=PressureSolve()`)."""
        groups = {k: v for k, v in fields.items() if k in GROUPS}
        by_group: dict = {}
        for name, value in fields.items():
            if name in GROUPS:
                continue
            if name not in GROUP_OF:
                raise ValueError(f"solver.{name}: not a solver field; the fields are {', '.join(GROUP_OF)}")
            by_group.setdefault(GROUP_OF[name], {})[name] = value
        for group, changes in by_group.items():
            groups[group] = dataclasses.replace(groups.get(group, getattr(self, group)), **changes)
        return dataclasses.replace(self, **groups)

    # the scheme's values of the fields left at None
    def _scheme_default(self, field: str):
        value = getattr(self.method, field)
        return SCHEME_DEFAULTS[self.method.scheme][field] if value is None else value

    def fluid_packing(self, dimension: int) -> str:
        """The fluid lattice of a scene of this dimension: the stable scheme packs 2D fluid
        hexagonally; 3D and the paper's scheme use the square (cubic) one [choice:
        docs/method-choices.md, "3D: the fcc packing"]."""
        if self.method.packing is not None:
            return self.method.packing
        return "hexagonal" if self.method.scheme == "stable" and dimension == 2 else "square"

    @property
    def closure(self) -> str:
        """How surface rows are closed: "flag" (eqs. 10-13 as written) or "ramp"."""
        return self._scheme_default("surface_closure")

    @property
    def virtual_weight(self) -> float:
        """The weight of eq. 13's virtual particles in a surface row."""
        return float(self._scheme_default("surface_virtual"))

    @property
    def virtual_excess(self) -> str:
        """What the virtual particles beyond the first weight hold: "atmosphere" or "last_pressure"."""
        return self._scheme_default("surface_virtual_excess")

    @property
    def deviation(self) -> str:
        """Which density deviation sources pressure: "signed" (eq. 8) or "compression"."""
        return self._scheme_default("density_deviation")

    @property
    def reads_last_pressure(self) -> bool:
        """Whether a step reads the pressure of the last one beyond the solve's start: that
        pressure is then part of the dynamical state."""
        return self.virtual_excess == "last_pressure" and self.virtual_weight > 1

    def two_level(self, width_in_spacings: float) -> bool:
        """Whether a domain this many spacings wide (its largest extent / l0) gets the two-level
        preconditioner."""
        if self.pressure.preconditioner == "auto":
            return width_in_spacings >= self.pressure.coarse_from
        return self.pressure.preconditioner == "two-level"

    @property
    def dtype(self):
        import jax.numpy as jnp  # config stays importable without jax (case files are checked before it loads)
        return jnp.float64 if self.compile.precision == "float64" else jnp.float32
