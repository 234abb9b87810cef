"""The compiled passes between an element and its 9 particles; local.

An element's particles (8 corners, then the centre: ``conn``) are rows of the rank's owned
+ ghost particle arrays. Moving data from particles to elements is a gather per element, on
numba's threads. Moving forces and energy shares back scatters to rows shared by several
elements: on one thread in element order, and on several each thread sums its share of
the elements into sums of its own, which are then added (as the pair kernels do: the result
differs from one thread's by round-off only). A gather per particle over its elements was
tried and is slower on two threads than this scatter on one: the pass is bound by memory
traffic, and the scatter reads the element arrays in order.
"""

from __future__ import annotations

import numba
import numpy as np

from hybrid_fx.threads import chunk, threads_for

#: Elements per thread below which the scatter runs on one thread.
MIN_ELEMENTS_PER_THREAD = 5_000


@numba.njit(cache=True, parallel=True)
def gather_corners(xg, conn, x, xc):
    """x[e, k] = xg[conn[e, k]] for the 8 corners, xc[e] = xg[conn[e, 8]]; local."""
    for e in numba.prange(conn.shape[0]):
        for k in range(8):
            for c in range(3):
                x[e, k, c] = xg[conn[e, k], c]
        for c in range(3):
            xc[e, c] = xg[conn[e, 8], c]


@numba.njit(cache=True, parallel=True)
def element_means(conn, values, out):
    """out[e] = mean of values over the element's 9 particles; local."""
    for e in numba.prange(conn.shape[0]):
        s = 0.0
        for k in range(9):
            s += values[conn[e, k]]
        out[e] = s / 9.0


@numba.njit(cache=True)
def _scatter_range(lo, hi, conn, f_shear, f_tension, fcentre, keep2, keep1, share, out):
    """:func:`scatter_scaled` of the elements [lo, hi); local."""
    shares = share.shape[0] > 0
    for e in range(lo, hi):
        for k in range(8):
            for c in range(3):
                out[conn[e, k], c] += keep2[e] * f_shear[e, k, c] + keep1[e] * f_tension[e, k, c]
        for c in range(3):
            out[conn[e, 8], c] += keep1[e] * fcentre[e, c]
        if shares:
            for k in range(9):
                out[conn[e, k], 3] += share[e]


@numba.njit(cache=True, parallel=True)
def _scatter_threads(nt, conn, f_shear, f_tension, fcentre, keep2, keep1, share, out):
    buf = np.empty((nt, out.shape[0], 4))
    for t in numba.prange(nt):
        buf[t] = 0.0  # each thread zeroes (and first touches) its own sums
        lo, hi = chunk(conn.shape[0], t, nt)
        _scatter_range(lo, hi, conn, f_shear, f_tension, fcentre, keep2, keep1, share, buf[t])
    for p in numba.prange(out.shape[0]):
        for t in range(nt):
            for c in range(4):
                out[p, c] += buf[t, p, c]


def scatter_scaled(conn, f_shear, f_tension, fcentre, keep2, keep1, share, out):
    """Element forces and shares onto the particle rows of out (rows, 4); local.

    out[corner, :3] += keep2 f_shear + keep1 f_tension, out[centre, :3] += keep1 fcentre: the
    element forces after a damage increment at fixed positions (U2 scales by keep2 and U1 by
    keep1, so their gradients do too). out[p, 3] += share[e] for each of the element's 9
    particles, unless share is empty.
    """
    nt = threads_for(conn.shape[0], MIN_ELEMENTS_PER_THREAD)
    if nt == 1:
        _scatter_range(0, conn.shape[0], conn, f_shear, f_tension, fcentre, keep2, keep1,
                       share, out)
    else:
        _scatter_threads(nt, conn, f_shear, f_tension, fcentre, keep2, keep1, share, out)


@numba.njit(cache=True)
def node_max(conn, values, keep, out):
    """out[k, 0] = max(out[k, 0], values[e]) over the kept elements e with node k; in place."""
    for e in range(conn.shape[0]):
        if keep[e]:
            for k in range(conn.shape[1]):
                if values[e] > out[conn[e, k], 0]:
                    out[conn[e, k], 0] = values[e]
