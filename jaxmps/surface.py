"""Free-surface detection (eqs. 10-11)."""
from __future__ import annotations



def free_surface(density_ratio, asymmetry, candidate, solver, surface_asymmetry0):
    """Surface flags: n/n0 < low is surface, n/n0 > high interior, and in between a particle
    is surface when its neighbourhood is lopsided, |F| > alpha |F|0 (eq. 11).
    `candidate` masks the particles that may be surface (fluid and wall, never ghost)."""
    lopsided = asymmetry > solver.surface_alpha * surface_asymmetry0
    surface = (density_ratio < solver.surface_low) | ((density_ratio <= solver.surface_high) & lopsided)
    return surface & candidate
