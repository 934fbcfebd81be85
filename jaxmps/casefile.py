"""Case files in TOML: read (stdlib `tomllib`) into the frozen `Case` dataclasses and validated;
written back as commented TOML (`jaxmps show-case`), and changed field by field (`--set`).

One mechanism serves all three: a case is turned into plain data (`to_dict`), edited, and
rebuilt by `from_dict`, which checks every key and type before any dataclass is built, so a
case file, a `--set` and `show-case` output all meet the same checks and the same messages.
No jax import here: a bad file is reported at once.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
from pathlib import Path

from . import case as _cases
from .config import Solver
from .params import TRACED, Fluid, MotionSpec

# section -> dataclass; `probes` is an array of tables, the top level holds name, description, gravity
SECTIONS = {"scene": _cases.SceneSpec, "fluid": Fluid, "time": _cases.TimeSpec, "motion": MotionSpec,
            "solver": Solver, "output": _cases.OutputSpec}
TOP = ("name", "description", "gravity")
PROBE_FIELDS = ("name", "kind", "position")
AUTO = "auto"  # how a case file writes None: the scheme's value

# every field a user can type: (unit, meaning). tests/test_casefile.py checks this covers them all.
FIELDS = {
    "name": ("", "case name, used for the default output folder"),
    "description": ("", "one line saying what the case is"),
    "scene.type": ("", "tank (open-top tank filled to depth) | box (closed box holding fluid blocks) | drop (free fluid body)"),
    "scene.dimension": ("", "2 or 3"),
    "scene.tank": ("m", "inner size [width, (length,) height] of the tank or box"),
    "scene.depth": ("m", "still-water depth of a tank"),
    "scene.l0": ("m", "initial particle spacing"),
    "scene.blocks": ("m", "box: fluid blocks [[lo...], [hi...]], inside the box"),
    "scene.radius": ("m", "drop: radius (half-width for a square)"),
    "scene.shape": ("", "drop: circle | square"),
    "scene.deformation": ("", "drop (circle): mode-2 deformation eps, r = R (1 + eps cos 2 theta) in 2D, R (1 + eps P2) in 3D"),
    "scene.initial_mode": ("", "tank: start with the linear standing wave of this mode along x (0: at rest)"),
    "scene.initial_amplitude": ("m", "tank: surface amplitude of that initial wave"),
    "scene.walls": ("", "tank, box: 'particles' (a wall-particle lattice), 'planes' (walls as planes, no wall "
                        "particles; any packing) or 'auto' (planes in 3D on the square lattice, else particles)"),
    "scene.wall_velocity": ("", "walls as planes: the viscous term's wall, 'no-slip' or 'slip'"),
    **{f.key: (f.unit, f.meaning) for f in TRACED},
    "time.dt": ("s", "time step"),
    "time.t_end": ("s", "simulated end time"),
    "time.chunk_steps": ("steps", "steps per compiled chunk: checks, saving and progress happen between chunks"),
    "time.settle": ("s", "damped relaxation of the lattice start before t = 0 (0: none)"),
    "solver.method.scheme": ("", "stable (2D fluid packed hexagonally, surface rows closed by a ramp, eq. 13's "
                          "virtual particles weighted 4: still water linearly stable and quiet) or paper (the square lattice and eq. 13 as written)"),
    "solver.method.packing": ("", "fluid lattice: auto (the scheme's), square, hexagonal (2D) or fcc (3D)"),
    "solver.method.surface_virtual": ("", "weight of eq. 13's virtual particles in a surface row; auto: the scheme's "
                                   "(stable 4, paper 1)"),
    "solver.method.surface_closure": ("", "how much of a row is closed as free surface: flag (eqs. 10-13), ramp "
                                   "(continuous in n/n0), auto: the scheme's (stable ramp, paper flag)"),
    "solver.method.surface_virtual_excess": ("", "the pressure the virtual particles beyond the first weight hold: "
                                          "atmosphere (p = 0), last_pressure (the row's pressure of the last step: "
                                          "the excess resists only a change of pressure), auto: the scheme's (stable "
                                          "last_pressure, paper atmosphere)"),
    "solver.method.gamma": ("", "eq. 8: weight of the density-deviation source, in [0, 1]"),
    "solver.method.density_deviation": ("", "which density deviation sources pressure: signed (eq. 8), compression "
                                     "(only n* > n0: no suction from a thinned surface layer), auto: the "
                                     "scheme's (signed)"),
    "solver.pressure.cg_tol": ("", "relative residual the pressure solve must reach"),
    "solver.pressure.cg_maxiter": ("", "iteration cap of the pressure solve"),
    "solver.pressure.residual_precision": ("", "working (the run's precision) | float64 (float32 CG, float64 residual and "
                                  "solution: mixed-precision refinement, reaches cg_tol below float32's floor)"),
    "solver.pressure.preconditioner": ("", "auto | two-level (Jacobi + coarse-grid correction) | jacobi"),
    "solver.pressure.coarse_from": ("l0", "auto: two-level from this domain width on (its largest extent)"),
    "solver.pressure.coarse_unknowns": ("", "two-level: unknowns per coarse cell, averaged over the domain"),
    "solver.pressure.coarse_max_cells": ("", "two-level: most coarse cells (factored by slabs across the first axis at each neighbour-list rebuild)"),
    "solver.pressure.coarse_face_cells": ("", "two-level: most coarse cells across the first axis (a slab's face; bounds the factors' cost in 3D)"),
    "solver.pressure.coarse_correction": ("", "two-level: deflation (the coarse part first, Jacobi on what it left, balanced: symmetric) | additive (their sum)"),
    "solver.operators.re_density": ("l0", "radius of number density, gradient and surface detection"),
    "solver.operators.re_laplacian": ("l0", "radius of the Laplacian (pressure equation, viscosity)"),
    "solver.operators.kernel": ("", "improved (eq. 3) | classic (re/r - 1)"),
    "solver.operators.gradient": ("", "corrected (eq. 5 and eq. 6 with the corrective matrix M^-1) | symmetric (the paper's "
                        "p_j + p_i, uncorrected) | classic (p_j - p_min)"),
    "solver.operators.correction_det_low": ("", "corrected: no correction where det M is at or below this"),
    "solver.operators.correction_det_high": ("", "corrected: full correction where det M is at or above this (a full "
                                   "neighbourhood has det M = 1, a flat free surface about 0.5)"),
    "solver.method.clamp_negative_pressure": ("", "negative pressure is applied (and written) as 0"),
    "solver.method.ghost_pressure": ("", "hydrostatic (from the nearest wall particle) | copy (its value)"),
    "solver.method.surface_low": ("", "eq. 10: n/n0 below this is free surface"),
    "solver.method.surface_high": ("", "eq. 10: n/n0 above this is interior"),
    "solver.method.surface_alpha": ("", "eq. 11: in between, surface when |F| > alpha |F|0"),
    "solver.checks.courant_max": ("", "a run stops when max|u| dt / l0 passes this"),
    "solver.checks.max_escaped": ("", "fraction of the fluid particles that may leave the domain (frozen, out of the flow, "
                           "counted) before a run stops"),
    "solver.neighbors.neighbor_skin": ("l0", "neighbour-list skin"),
    "solver.neighbors.capacity_multiplier": ("", "neighbour-list capacity over the count at allocation"),
    "solver.neighbors.neighbor_list": ("", "neighbour-list build: \"sorted\" cell list (default) or \"jax-md\""),
    "solver.compile.precision": ("", "float32 | float64"),
    "solver.compile.cpu_ynn_fusions": ("", "keep XLA's YNNPACK fusions in CPU compiles (false: faster 2D steps and 3D rebuilds; docs/case-files.md)"),
    "output.frame_every": ("steps", "steps between saved frames, a multiple of time.chunk_steps; 0: every chunk"),
    "probes.name": ("", "probe name (the dataset /probes/<name>)"),
    "probes.kind": ("", "wave (highest particle) | wave-column (smooth) | wall-max | pressure (wall) | fluid-pressure"),
    "probes.position": ("m", "wave: horizontal [x(, y)]; pressure: a point near a wall; fluid-pressure: a point; wall-max: []"),
}


def _suggest(key: str, allowed) -> str:
    close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _type_name(default) -> str:
    if isinstance(default, bool):
        return "a boolean (true or false)"
    if isinstance(default, int):
        return "an integer"
    if isinstance(default, float):
        return "a number"
    if isinstance(default, str):
        return "a string"
    return "an array"


def _coerce(field: str, value, default):
    """A TOML value as the type of the field's default, or a ValueError naming field, value and type."""
    bad = ValueError(f"{field}: {value!r} must be {_type_name(default)}")
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise bad
        return _as_tuple(field, value)
    raise bad


def _as_tuple(field, value):
    out = []
    for v in value:
        if isinstance(v, (list, tuple)):
            out.append(_as_tuple(field, v))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append(float(v))
        else:
            raise ValueError(f"{field}: {value!r} must hold numbers only")
    return tuple(out)


def _plain(x):
    """A field's value as TOML data: tuples as lists, a nested dataclass as a table, None as "auto"."""
    if dataclasses.is_dataclass(x):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, (tuple, list)):
        return [_plain(v) for v in x]
    return AUTO if x is None else x


def to_dict(case) -> dict:
    """The case as plain TOML-compatible data (tuples as lists, groups as sub-tables)."""
    d = {k: getattr(case, k) for k in TOP}
    for sec in SECTIONS:
        d[sec] = _plain(getattr(case, sec))
    d["probes"] = [{f: _plain(getattr(p, f)) for f in PROBE_FIELDS} for p in case.probes]
    return d


def _groups(cls) -> dict:
    """The fields of `cls` that are tables of their own (dataclass defaults): name -> class."""
    return {f.name: type(f.default) for f in dataclasses.fields(cls) if dataclasses.is_dataclass(f.default)}


def _optional(field) -> bool:
    return "None" in str(field.type)


def _coerce_field(key: str, field, value):
    """`value` as the type of `field`; an optional field (None: the scheme's) reads "auto" as None
    (and 0, as older files wrote an unset weight)."""
    if _optional(field):
        if value == AUTO or (value == 0 and not isinstance(value, (str, bool))):
            return None
        return _coerce(key, value, 0.0 if "float" in str(field.type) else "")
    return _coerce(key, value, field.default)


def _build(cls, table, prefix: str):
    """A dataclass from a TOML table: keys checked and typed; a group's table builds its group, and
    a group's field written flat in the parent table (older files) goes to that group."""
    if not isinstance(table, dict):
        raise ValueError(f"{prefix}: {table!r} must be a table [{prefix}]")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    groups = _groups(cls)
    owner = {name: g for g, sub in groups.items() for name in (f.name for f in dataclasses.fields(sub))}
    values, routed = {}, {}
    for key, value in table.items():
        if key in groups:
            routed.setdefault(key, {}).update(value if isinstance(value, dict) else {None: value})
        elif key in fields:
            values[key] = _coerce_field(f"{prefix}.{key}", fields[key], value)
        elif key in owner:
            routed.setdefault(owner[key], {})[key] = value
        else:
            known = [*fields, *owner]
            raise ValueError(f"{prefix}.{key}: unknown key{_suggest(key, known)}; [{prefix}] has "
                             f"{', '.join(known)}")
    for g, sub_table in routed.items():
        if None in sub_table:
            raise ValueError(f"{prefix}.{g}: {sub_table[None]!r} must be a table [{prefix}.{g}]")
        values[g] = _build(groups[g], sub_table, f"{prefix}.{g}")
    return cls(**values)


def from_dict(data: dict, source: str = "case"):
    """Build and validate a Case from plain data; every error names the field and the value."""
    if not isinstance(data, dict):
        raise ValueError(f"{source}: a case must be a table")
    allowed = (*TOP, *SECTIONS, "probes")
    for key in data:
        if key not in allowed:
            raise ValueError(f"{key}: unknown key{_suggest(key, allowed)}; a case has {', '.join(allowed)}")
    defaults = _cases.Case("")
    top = {}
    for key in TOP:
        if key in data:
            top[key] = _coerce(key, data[key], getattr(defaults, key))
    if not top.get("name"):
        if source.endswith(".toml"):
            top["name"] = Path(source).stem
        else:
            raise ValueError("name: missing; a case needs a name (a string)")
    sections = {sec: _build(cls, data.get(sec, {}), sec) for sec, cls in SECTIONS.items()}
    probes = data.get("probes", [])
    if not isinstance(probes, list):
        raise ValueError(f"probes: {probes!r} must be an array of tables [[probes]]")
    built = []
    for i, p in enumerate(probes):
        if not isinstance(p, dict):
            raise ValueError(f"probes[{i}]: {p!r} must be a table")
        for key in p:
            if key not in PROBE_FIELDS:
                raise ValueError(f"probes.{key}: unknown key{_suggest(key, PROBE_FIELDS)}; a probe has "
                                 f"{', '.join(PROBE_FIELDS)}")
        for key in ("name", "kind"):
            if key not in p:
                raise ValueError(f"probes[{i}].{key}: missing")
        built.append(_cases.ProbeSpec(_coerce("probes.name", p["name"], ""), _coerce("probes.kind", p["kind"], ""),
                                      _coerce("probes.position", p.get("position", []), ())))
    names = [p.name for p in built]
    for n in names:
        if names.count(n) > 1:
            raise ValueError(f"probes.name: {n!r} is used twice; probe names must be unique")
    return _cases.Case(**top, **sections, probes=tuple(built))


def loads(text: str, source: str = "case"):
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{source}: not valid TOML: {e}") from None
    return from_dict(data, source)


def load(path):
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"case file: {str(path)!r} does not exist")
    return loads(path.read_text(), str(path))


def parse_value(text: str):
    """A `--set` value as TOML (numbers, booleans, arrays, quoted strings); a bare word is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_sets(case, assignments):
    """`--set section.key=value` changes, through the same checks as a case file."""
    data = to_dict(case)
    for item in assignments:
        key, eq, text = item.partition("=")
        key = key.strip()
        if not eq:
            raise ValueError(f"--set: {item!r} must be section.key=value, e.g. scene.l0=0.01")
        section, dot, name = key.partition(".")
        if section == "probes":
            raise ValueError(f"--set: {key!r}: probes are edited in a case file (jaxmps show-case NAME > case.toml)")
        if not dot:
            if section not in TOP:
                raise ValueError(f"{key}: unknown key{_suggest(key, [*TOP, *(f'{s}.' for s in SECTIONS)])}")
            data[section] = parse_value(text)
            continue
        if section not in SECTIONS:
            raise ValueError(f"{section}: unknown section{_suggest(section, SECTIONS)}; sections are "
                             f"{', '.join(SECTIONS)}")
        table = data[section]
        group, dot, leaf = name.rpartition(".")
        if group:  # section.group.field
            table = table.setdefault(group, {})
        elif leaf not in table:  # a group's field named flat: the group that holds it
            table = next((t for t in table.values() if isinstance(t, dict) and leaf in t), table)
        table[leaf] = parse_value(text)
    return from_dict(data, "--set")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _comment(key):
    unit, meaning = FIELDS[key]
    return f"  # {meaning}" + (f" [{unit}]" if unit else "")


def dumps(case) -> str:
    """The case as TOML, every field present and commented (unit, meaning); `loads(dumps(c)) == c`."""
    d = to_dict(case)
    lines = [f"# jaxmps case {case.name!r}. Units SI; edit and run with: jaxmps run FILE.toml", ""]
    for key in TOP:
        lines.append(f"{key} = {_toml_value(d[key])}{_comment(key)}")
    def table(name, values):
        if any(not isinstance(v, dict) for v in values.values()):  # a table of groups alone needs no header
            lines.extend(["", f"[{name}]"])
        lines.extend(f"{k} = {_toml_value(v)}{_comment(f'{name}.{k}')}" for k, v in values.items()
                     if not isinstance(v, dict))
        for k, v in values.items():
            if isinstance(v, dict):
                table(f"{name}.{k}", v)

    for sec in SECTIONS:
        table(sec, d[sec])
    for p in d["probes"]:
        lines += ["", "[[probes]]"]
        for key in PROBE_FIELDS:
            lines.append(f"{key} = {_toml_value(p[key])}{_comment(f'probes.{key}')}")
    return "\n".join(lines) + "\n"
