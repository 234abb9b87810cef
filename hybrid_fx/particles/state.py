"""Compiled per-particle passes over the blocked state that every evaluation makes; local.

Each replaces a few numpy temporaries of the size of the state (measured on the bench
lattice: together about 10% of a particle-only right-hand side).
"""

from __future__ import annotations

import numba


@numba.njit(cache=True)
def max_displacement_squared(x, x_ref):
    """max_i |x_i - x_ref_i|^2 [cm2] over the rows of two (n, 3) arrays (0 if empty)."""
    worst = 0.0
    for i in range(x.shape[0]):
        s = 0.0
        for c in range(3):
            d = x[i, c] - x_ref[i, c]
            s += d * d
        if s > worst:
            worst = s
    return worst


@numba.njit(cache=True)
def velocities(y, mass, v):
    """Velocities p / m of the blocked state (n, 7) into v (n, 3); returns max |v|^2 [cm2/us2]."""
    worst = 0.0
    for i in range(y.shape[0]):
        s = 0.0
        for c in range(3):
            vc = y[i, 3 + c] / mass[i]
            v[i, c] = vc
            s += vc * vc
        if s > worst:
            worst = s
    return worst
