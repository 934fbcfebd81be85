"""Case files (TOML): round trip, documentation of every field, and one clear error per bad input."""
import dataclasses

import pytest

from jaxmps import casefile, cases


def all_keys():
    def fields(prefix, cls):
        out = []
        for f in dataclasses.fields(cls):
            group = dataclasses.is_dataclass(f.default)
            out += fields(f"{prefix}.{f.name}", type(f.default)) if group else [f"{prefix}.{f.name}"]
        return out
    keys = list(casefile.TOP)
    for sec, cls in casefile.SECTIONS.items():
        keys += fields(sec, cls)
    keys += [f"probes.{k}" for k in casefile.PROBE_FIELDS]
    return keys


def test_every_field_is_documented_with_unit_and_meaning():
    assert set(casefile.FIELDS) == set(all_keys())
    assert all(meaning for _, meaning in casefile.FIELDS.values())


@pytest.mark.parametrize("name", list(cases.CASES))
def test_every_builtin_case_round_trips_through_toml(name):
    c = cases.get(name)
    assert casefile.loads(casefile.dumps(c)) == c


def test_a_minimal_file_takes_defaults_and_its_name_from_the_file(tmp_path):
    p = tmp_path / "my-tank.toml"
    p.write_text('[scene]\nl0 = 0.04\n[time]\ndt = 4e-3\n[[probes]]\nname = "mid"\nkind = "wave"\nposition = [0.5]\n')
    c = casefile.load(p)
    assert c.name == "my-tank" and c.scene.l0 == 0.04 and c.time.dt == 0.004
    assert c.probes == (cases.ProbeSpec("mid", "wave", (0.5,)),)
    assert c.solver == cases.Solver() and c.scene.depth == cases.SceneSpec().depth


def test_sets_go_through_the_same_checks_and_parse_toml_values():
    base = cases.get("still-water-2d")
    c = casefile.apply_sets(base, ["scene.l0=0.01", "time.dt=1e-3", "solver.operators.gradient=classic",
                                   "solver.method.clamp_negative_pressure=false", "scene.tank=[1.0, 0.5]"])
    assert (c.scene.l0, c.time.dt, c.solver.operators.gradient) == (0.01, 0.001, "classic")
    assert c.solver.method.clamp_negative_pressure is False and c.scene.tank == (1.0, 0.5)


@pytest.mark.parametrize("text, message", [
    ("[scene]\nl0 = 0.0\n", "scene.l0: 0.0 must be a positive length"),
    ("[scene]\nl0 = -0.02\n", "scene.l0: -0.02 must be a positive length"),
    ("[scene]\nlo = 0.02\n", "scene.lo: unknown key (did you mean 'l0'?)"),
    ("[solver]\ngama = 0.1\n", "solver.gama: unknown key (did you mean 'gamma'?)"),
    ("[scen]\nl0 = 0.02\n", "scen: unknown key (did you mean 'scene'?)"),
    ("[time]\nchunk_steps = 10.5\n", "time.chunk_steps: 10.5 must be an integer"),
    ("[time]\ndt = \"small\"\n", "time.dt: 'small' must be a number"),
    ("[solver]\nclamp_negative_pressure = 1\n", "solver.method.clamp_negative_pressure: 1 must be a boolean"),
    ("[time]\ndt = 0.01\n", "time.dt: 0.01 s is too large for l0 = 0.02 m"),
    ("[scene]\ndepth = 0.7\n", "scene.depth: 0.7 m must be in (0, tank height 0.4 m]"),
    ("[scene]\ntype = \"box\"\ntank = [1.0, 0.6]\nblocks = [[[0.0, 0.0], [1.2, 0.5]]]\n",
     "scene.blocks[0]: [[0.0, 0.0], [1.2, 0.5]] puts fluid outside the box"),
    ("[[probes]]\nname = \"p\"\nkind = \"wave\"\nposition = [1.5]\n", "probes.position: [1.5] (probe 'p') is outside the tank"),
    ("[[probes]]\nname = \"p\"\nkind = \"pressure\"\nposition = [0.5, -0.3]\n", "probes.position: [0.5, -0.3] (probe 'p') is outside"),
    ("[[probes]]\nname = \"p\"\nkind = \"gauge\"\n", "probes.kind: 'gauge' (probe 'p') is not one of"),
    ("[output]\nframe_every = 150\n", "output.frame_every: 150 steps must be a multiple of time.chunk_steps = 100"),
    ("[scene\n", "not valid TOML"),
])
def test_bad_input_is_one_clear_error(text, message):
    with pytest.raises(ValueError) as e:
        casefile.loads(text, "case.toml")
    assert message in str(e.value)
    assert "\n" not in str(e.value)


def test_a_missing_file_is_named():
    with pytest.raises(ValueError, match="case file: 'nowhere.toml' does not exist"):
        casefile.load("nowhere.toml")


def test_the_case_file_docs_list_every_field_and_their_example_loads():
    from pathlib import Path
    text = (Path(__file__).parents[1] / "docs" / "case-files.md").read_text()
    assert all(f"| `{k}` |" in text for k in casefile.FIELDS)
    example = text.split("```toml\n", 1)[1].split("```", 1)[0]
    c = casefile.loads(example, "docs example")
    assert c.name == "shallow-faraday" and c.motion.heave_omega == 7.4 and len(c.probes) == 2


def test_surface_tension_brings_the_capillary_time_step_bound():
    text = "[fluid]\nsurface_tension = 0.0728\n[scene]\ntype = \"drop\"\nradius = 0.01\nl0 = 0.001\n[time]\ndt = 0.002\n"
    with pytest.raises(ValueError, match=r"time.dt: 0.002 s is above the capillary bound"):
        casefile.loads(text, "drop.toml")
    assert casefile.loads(text.replace("0.002", "0.0005"), "drop.toml").time.dt == 0.0005


def test_the_solver_groups_read_old_flat_keys_and_auto():
    # a case file of the flat [solver] table (before the groups) still reads, "auto" and an unset
    # weight of 0 are None (the scheme's value), and show-case writes the groups
    old = casefile.loads('name = "old"\n[solver]\ncg_tol = 1e-6\nscheme = "paper"\nsurface_virtual = 0.0\n'
                         'packing = "auto"\n')
    assert old.solver.pressure.cg_tol == 1e-6 and old.solver.method.scheme == "paper"
    assert old.solver.method.surface_virtual is None and old.solver.method.packing is None
    assert old.solver.virtual_weight == 1.0 and old.solver.fluid_packing(2) == "square"  # the paper's
    text = casefile.dumps(old)
    assert "[solver.pressure]" in text and casefile.loads(text) == old
    assert casefile.apply_sets(old, ["solver.cg_tol=1e-7"]).solver.pressure.cg_tol == 1e-7
    assert casefile.apply_sets(old, ["solver.pressure.cg_tol=1e-8"]).solver.pressure.cg_tol == 1e-8
    assert old.override({"solver.cg_maxiter": 7}).solver.pressure.cg_maxiter == 7
    with pytest.raises(ValueError, match=r"solver.cg_tl: unknown key \(did you mean 'cg_tol'\?\)"):
        casefile.loads('name = "x"\n[solver]\ncg_tl = 1e-6\n')
    with pytest.raises(ValueError, match=r"solver.pressure.cg_tol: 'tight' must be a number"):
        casefile.loads('name = "x"\n[solver.pressure]\ncg_tol = "tight"\n')


def test_a_solver_is_its_groups_and_replace_names_a_field():
    from jaxmps.config import Compile, PressureSolve, Solver
    grouped = Solver(pressure=PressureSolve(cg_tol=1e-7), compile=Compile(precision="float64"))
    assert Solver().replace(cg_tol=1e-7, precision="float64") == grouped
    assert grouped.pressure.cg_tol == 1e-7 and grouped.method.scheme == "stable"
    with pytest.raises(ValueError, match="solver.cg_tl: not a solver field"):
        Solver().replace(cg_tl=1.0)
    with pytest.raises(ValueError, match=r"solver.pressure.cg_maxiter: 0 must be an integer >= 1"):
        PressureSolve(cg_maxiter=0)
