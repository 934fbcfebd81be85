"""jaxmps: a JAX-accelerated, differentiable MPS solver for free-surface flow.

    import jaxmps
    sim = jaxmps.Simulation(jaxmps.cases.get("drop-coarse-2d"))
    out = sim.rollout(sim.params(), n_steps=50)      # pure: jax.grad / jax.vmap / jax.jit take it

The main names:

- `cases`: the shipped cases (`cases.get(name)`, `cases.CASES`) and `Case`, a case as plain data.
- `Simulation`: the host loop over a compiled scene; `rollout(params, n_steps)` (pure),
  `run(t_end)` (checked, chunked), `run_batch` (vmapped members).
- `stepper(model)` -> `init_fn, step_fn`, `allocate(model, state, headroom)` and the pure
  `rollout.rollout(step_fn, probes, state, neighbours, params, n_steps)`: the functional core.
- `Params`: the traced parameters as one pytree (tank motion, density, viscosity, surface
  tension, gravity).
- `sweep`: batched sweeps over parameters (`sweep.run(case, {"motion.heave_omega": [...]})`).
- `fit`, `load_data`: fitting parameters to probe records, with standard errors (`jaxmps.calibrate`);
  `gradient_plan(sim, n_steps)`: the checkpoints that keep `jax.grad` of a rollout within memory.
- `theory`: linear sloshing theory (natural frequencies, Mathieu tongues).
- `casefile`: case files in TOML (`casefile.load`, `casefile.dumps`).

Importing the package is cheap; the solver modules (which import jax and jax-md) load when a
name is first used.
"""
__version__ = "0.1.0"

# name -> (module, attribute or None for the module itself), loaded on first use
_LAZY = {
    "cases": ("cases", None),
    "Case": ("cases", "Case"),
    "Simulation": ("simulation", "Simulation"),
    "Setup": ("simulation", "Setup"),
    "Rollout": ("results", "Rollout"),
    "stepper": ("step", "stepper"),
    "rollout": ("rollout", None),
    "allocate": ("neighbors", "allocate"),
    "Params": ("params", "Params"),
    "sweep": ("sweep", None),
    "fit": ("calibrate", "fit"),
    "load_data": ("calibrate", "load_data"),
    "gradient_plan": ("gradient_memory", "plan"),
    "theory": ("theory", None),
    "casefile": ("casefile", None),
}
__all__ = ["__version__", *_LAZY]


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'jaxmps' has no attribute {name!r}")
    import importlib
    module, attribute = _LAZY[name]
    mod = importlib.import_module(f".{module}", __name__)
    return mod if attribute is None else getattr(mod, attribute)


def __dir__():
    return sorted(__all__)
