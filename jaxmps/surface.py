"""Free-surface detection (eqs. 10-11) and the share of each row the pressure equation closes as
free surface."""
from __future__ import annotations

import jax.numpy as jnp


def free_surface(density_ratio, asymmetry, candidate, solver, surface_asymmetry0):
    """Surface flags: n/n0 < low is surface, n/n0 > high interior, and in between a particle
    is surface when its neighbourhood is lopsided, |F| > alpha |F|0 (eq. 11).
    `candidate` masks the particles that may be surface (fluid and wall, never ghost)."""
    lopsided = asymmetry > solver.method.surface_alpha * surface_asymmetry0
    surface = (density_ratio < solver.method.surface_low) | ((density_ratio <= solver.method.surface_high) & lopsided)
    return surface & candidate


def closure_share(density_ratio, surface, solver):
    """How much of each row the pressure equation closes as free surface (eq. 13's virtual
    particles, no density source), in [0, 1]. "flag" (the paper): 1 on flagged rows, 0 elsewhere.
    "ramp": (surface_high - n/n0) / (surface_high - surface_low) clipped to [0, 1], continuous in
    the positions, so a particle crossing a threshold changes its row by nothing instead of by
    the whole virtual term; it reads n/n0 only, not eq. 11's asymmetry (docs/method-choices.md,
    "The stable scheme's surface closure")."""
    span = solver.method.surface_high - solver.method.surface_low
    if solver.closure == "flag" or span <= 0:
        return surface.astype(density_ratio.dtype)
    return jnp.clip((solver.method.surface_high - density_ratio) / span, 0.0, 1.0)
