"""What a run returns: `Result` (one run), `BatchResult` (vmapped members), `Rollout` (the pure
rollout), and `Chunk`, what the host loop hands to `on_chunk` after each completed chunk."""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .checks import OK
from .step import Diagnostics, State


class RunFailed(RuntimeError):
    def __init__(self, result):
        super().__init__(result.message)
        self.result = result


@dataclasses.dataclass
class Result:
    state: State  # the last good state
    diagnostics: dict  # name -> np.ndarray over accepted steps
    time: np.ndarray  # (T,) time after each accepted step
    status: int  # OK or a failure code
    message: str
    neighbor_reallocations: int = 0
    wall_seconds: float = 0.0
    probes: dict = dataclasses.field(default_factory=dict)  # name -> (T,) readings
    neighbors: object = None  # the neighbour list at the end, to continue without reallocating

    @property
    def ok(self) -> bool:
        return self.status == OK


class Chunk(NamedTuple):
    """What `on_chunk` receives after each completed chunk (accepted steps only)."""

    state: State  # the state at the chunk's end (the last good one if it stopped)
    neighbors: object  # the neighbour list that goes with it (saved for a bit-exact resume)
    diagnostics: Diagnostics  # (steps,) arrays
    probes: dict  # name -> (steps,) readings
    time: np.ndarray  # (steps,)
    # batches (run_batch): the fields above are (B, chunk_steps), and this (B, chunk_steps) mask
    # says which steps each member accepted; None for a single run (already filtered)
    accepted: np.ndarray | None = None
    # a sweep run in batches (jaxmps.sweep): which of the sweep's members this batch is
    members: slice | None = None


class Rollout(NamedTuple):
    """What `Simulation.rollout` returns: arrays only, so jax transforms take it as it is."""

    probes: dict  # name -> (n_steps,) readings after each step
    state: State  # the state after the last step
    diagnostics: Diagnostics  # (n_steps,) per-step figures
    # False when a step failed a check of the run loop (non-finite, pressure solve, Courant,
    # escaped fluid) or the neighbour list overflowed: then the readings are not to be trusted
    ok: jnp.ndarray


@dataclasses.dataclass
class BatchResult:
    """A batch of members: per-member lists (ragged: a failed member has fewer steps)."""

    state: State  # batched: the last good state of every member
    diagnostics: list  # [member] -> {name: (T_m,)}
    time: list  # [member] -> (T_m,)
    status: np.ndarray  # (B,) OK or a failure code
    message: list  # [member] -> "completed" or the reason it stopped
    neighbor_reallocations: int
    wall_seconds: float
    probes: dict  # name -> [member] -> (T_m,)
    steps: np.ndarray  # (B,) accepted steps of each member

    @property
    def ok(self) -> np.ndarray:
        return self.status == OK
