"""Compiled per-particle passes over the blocked state that every evaluation makes; local.

Each replaces a few numpy temporaries of the size of the state (measured on the bench
lattice: together about 10% of a particle-only right-hand side).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def displacement_extent(x, x_ref, out):
    """Extent of the displacements d_i = x_i - x_ref_i of two (n, 3) arrays, into out (7,).

    out[0] = max_i |d_i|^2 [cm2], out[1:4] = -min_i d_i and out[4:7] = max_i d_i per
    component [cm] (all to be reduced with MAX; an empty set gives 0 and -inf).
    """
    out[0] = 0.0
    for c in range(3):
        out[1 + c] = -np.inf
        out[4 + c] = -np.inf
    for i in range(x.shape[0]):
        s = 0.0
        for c in range(3):
            d = x[i, c] - x_ref[i, c]
            s += d * d
            if -d > out[1 + c]:
                out[1 + c] = -d
            if d > out[4 + c]:
                out[4 + c] = d
        if s > out[0]:
            out[0] = s


def relative_displacement_bound(extent):
    """An upper bound on max_ij |d_i - d_j| [cm] from :func:`displacement_extent`'s (7,).

    The smaller of twice the largest displacement and the diagonal of the displacements'
    bounding box: a body moving as a whole moves no pair apart, however far it went.
    """
    if not np.isfinite(extent[4]):
        return 0.0
    span = extent[4:7] + extent[1:4]
    return float(min(2.0 * np.sqrt(extent[0]), np.sqrt(np.dot(span, span))))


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
