"""Neighbour pairs in the current configuration: a sorted cell list, compiled.

Pairs (i, j), i < j, closer than a cutoff, among n local particles (owned first, then halo);
pairs of two halo particles are left out, since no owned particle needs them. Each pair is
tagged with its reference rest distance r0 if it is a reference nearest-neighbour pair
(centre and one of its cell's corners), and 0 otherwise.

The cell list sorts particles by cell key and finds neighbour cells by binary search, so its
memory is O(n) however far debris spreads (a dense grid over the bounding box is not).
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

_BITS = 21
_OFFSET = 1 << (_BITS - 1)


@numba.njit(cache=True)
def _cell_keys(x: npt.NDArray[np.float64], size: float) -> npt.NDArray[np.int64]:
    n = x.shape[0]
    keys = np.empty(n, dtype=np.int64)
    hi = (1 << _BITS) - 1
    for i in range(n):
        k = np.int64(0)
        for d in range(3):
            c = np.int64(np.floor(x[i, d] / size)) + _OFFSET
            if c < 0:
                c = np.int64(0)
            elif c > hi:
                c = np.int64(hi)
            k = (k << _BITS) | c
        keys[i] = k
    return keys


@numba.njit(cache=True)
def _pairs(x, cutoff, n_owned, capacity):
    """Pairs closer than cutoff, cell by cell; returns (i, j, count) or count > capacity.

    Particles are sorted by cell key (z in the lowest bits), so the three cells of one
    (x, y) column around a cell hold one contiguous run of the sorted particles: nine runs
    per cell. Their start moves forward monotonically as the cells are walked in key order,
    so nine pointers find them without a search. A pair is taken from its lower sorted
    position only.
    """
    n = x.shape[0]
    keys = _cell_keys(x, cutoff)
    order = np.argsort(keys)
    sk = keys[order]
    xs = np.empty((n, 3))
    for a in range(n):
        for d in range(3):
            xs[a, d] = x[order[a], d]
    c2 = cutoff * cutoff
    out_i = np.empty(capacity, np.int32)
    out_j = np.empty(capacity, np.int32)
    m = 0
    column = np.empty(9, np.int64)  # key offsets of the nine (x, y) columns
    q = 0
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            column[q] = (dx << (2 * _BITS)) + (dy << _BITS)
            q += 1
    first = np.zeros(9, np.int64)  # per column: the first sorted particle not below it
    a0 = 0
    while a0 < n:
        k = sk[a0]
        a1 = a0 + 1
        while a1 < n and sk[a1] == k:
            a1 += 1
        for q in range(9):
            lo, hi = k + column[q] - 1, k + column[q] + 1
            b0 = first[q]
            while b0 < n and sk[b0] < lo:
                b0 += 1
            first[q] = b0
            b1 = b0
            while b1 < n and sk[b1] <= hi:
                b1 += 1
            for a in range(a0, a1):
                i = order[a]
                for b in range(max(b0, a + 1), b1):
                    j = order[b]
                    if i >= n_owned and j >= n_owned:
                        continue
                    r2 = 0.0
                    for d in range(3):
                        s = xs[a, d] - xs[b, d]
                        r2 += s * s
                    if r2 < c2:
                        if m < capacity:
                            out_i[m] = min(i, j)
                            out_j[m] = max(i, j)
                        m += 1
        a0 = a1
    return out_i, out_j, m


@numba.njit(cache=True)
def _by_first_index(pi, pj, n):
    """The pairs reordered by i (a stable counting sort: j keeps its cell order); local.

    The pair kernels then walk particle i's data in memory order and j's within a band,
    instead of jumping across all particles cell by cell: 1.6x faster pair forces.
    """
    start = np.zeros(n + 1, np.int64)
    for p in range(pi.shape[0]):
        start[pi[p] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    oi = np.empty_like(pi)
    oj = np.empty_like(pj)
    for p in range(pi.shape[0]):
        q = start[pi[p]]
        oi[q] = pi[p]
        oj[q] = pj[p]
        start[pi[p]] = q + 1
    return oi, oj


@numba.njit(cache=True)
def _reference_rest(pi, pj, kind, key, ref_keys, ref_rest):
    r0 = np.zeros(pi.shape[0])
    for p in range(pi.shape[0]):
        i, j = pi[p], pj[p]
        if kind[i] == kind[j]:
            continue
        c, v = (i, j) if kind[i] == 1 else (j, i)
        for k in range(8):
            if ref_keys[c, k] == key[v]:
                r0[p] = ref_rest[c, k]
                break
    return r0


def neighbour_pairs(
    x: npt.NDArray[np.float64], *, cutoff: float, num_owned: int,
    kind: npt.NDArray[np.int32], key: npt.NDArray[np.int64],
    ref_keys: npt.NDArray[np.int64], ref_rest: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32], npt.NDArray[np.float64]]:
    """All pairs closer than ``cutoff`` among local particles; local (no communication).

    Args:
        x: Positions (n, 3) [cm], owned particles first.
        cutoff: Search radius [cm].
        num_owned: Particles [0, num_owned) are owned; pairs of two others are skipped.
        kind: CORNER (0) or CENTRE (1) per particle.
        key: Rank-independent particle ids.
        ref_keys: (n, 8) corner keys of centre particles.
        ref_rest: (n, 8) rest distances of those reference pairs [cm].

    Returns:
        (i, j, r0): pair indices with i < j, sorted by i (for memory locality), and each
        pair's reference rest distance (0 for pairs that are not reference nearest
        neighbours).
    """
    if cutoff <= 0:
        raise ValueError(f"cutoff must be positive, got {cutoff}")
    x = np.ascontiguousarray(x, dtype=np.float64)
    capacity = 16 * x.shape[0] + 16
    while True:
        pi, pj, m = _pairs(x, cutoff, num_owned, capacity)
        if m <= capacity:
            break
        capacity = m  # compressed debris: more pairs than guessed, count is now exact
    pi, pj = _by_first_index(pi[:m], pj[:m], x.shape[0])
    return pi, pj, _reference_rest(pi, pj, kind, key, ref_keys, ref_rest)
