"""jaxmps: a JAX-accelerated, differentiable MPS solver for free-surface flow.

Importing the package is cheap; the solver modules (which import jax and jax-md) load when
first used.
"""
__version__ = "0.1.0"
