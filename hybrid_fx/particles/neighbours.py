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

from hybrid_fx.threads import chunk, threads_for

_BITS = 21
#: Particles per thread below which the pair search runs on one thread.
MIN_PARTICLES_PER_THREAD = 20_000
#: Most threads of the sort by first index (each holds two counts per particle).
MAX_SORT_RUNS = 4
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
def _sorted_by_cell(x, cutoff):
    """Particles sorted by cell key: (sorted keys, order, sorted positions); local."""
    n = x.shape[0]
    keys = _cell_keys(x, cutoff)
    order = np.argsort(keys)
    sk = keys[order]
    xs = np.empty((n, 3))
    for a in range(n):
        for d in range(3):
            xs[a, d] = x[order[a], d]
    return sk, order, xs


@numba.njit(cache=True)
def _pairs_from(a_start, a_end, sk, order, xs, rs, n_owned, out_i, out_j, base, capacity):
    """The pairs of the sorted particles [a_start, a_end) (whole cells); returns their count.

    Particles are sorted by cell key (z in the lowest bits), so the three cells of one
    (x, y) column around a cell hold one contiguous run of the sorted particles: nine runs
    per cell. Their start moves forward monotonically as the cells are walked in key order,
    so nine pointers find them without a search (one binary search each to begin). A pair
    is taken from its lower sorted position only, when closer than the larger of its two
    particles' search radii ``rs`` (in sorted order). Pairs go to out[base:], at most
    ``capacity`` of them; the count returned may exceed it (nothing is written past).
    """
    n = sk.shape[0]
    column = np.empty(9, np.int64)  # key offsets of the nine (x, y) columns
    q = 0
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            column[q] = (dx << (2 * _BITS)) + (dy << _BITS)
            q += 1
    first = np.zeros(9, np.int64)  # per column: the first sorted particle not below it
    if a_start < a_end:
        for q in range(9):
            first[q] = np.searchsorted(sk, sk[a_start] + column[q] - 1)
    m = 0
    a0 = a_start
    while a0 < a_end:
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
                    c = max(rs[a], rs[b])
                    if r2 < c * c:
                        if m < capacity:
                            out_i[base + m] = min(i, j)
                            out_j[base + m] = max(i, j)
                        m += 1
        a0 = a1
    return m


@numba.njit(cache=True, parallel=True)
def _pairs(x, cutoff, radius, n_owned, capacity, chunks):
    """Pairs closer than the larger of their radii, cell by cell (cells of side cutoff).

    Returns (i, j, count), or count > capacity when the output was too short.

    The sorted particles are cut into ``chunks`` runs of whole cells, one per thread, each
    finding its pairs into its own share of the output; the shares are joined in order, so
    the list is the one a single pass makes, whatever the thread count.
    """
    n = x.shape[0]
    sk, order, xs = _sorted_by_cell(x, cutoff)
    rs = np.empty(n)
    for a in range(n):
        rs[a] = radius[order[a]]
    starts = np.empty(chunks + 1, np.int64)
    for t in range(chunks + 1):
        a = n * t // chunks
        while 0 < a < n and sk[a] == sk[a - 1]:
            a += 1  # a cell is never split
        starts[t] = max(a, starts[t - 1]) if t > 0 else 0
    share = capacity // chunks + 1
    out_i = np.empty(share * chunks, np.int32)
    out_j = np.empty(share * chunks, np.int32)
    counts = np.zeros(chunks, np.int64)
    for t in numba.prange(chunks):
        counts[t] = _pairs_from(starts[t], starts[t + 1], sk, order, xs, rs, n_owned, out_i,
                                out_j, t * share, share)
    m = 0
    for t in range(chunks):
        m += counts[t]
    if counts.max() > share:
        return out_i[:0], out_j[:0], max(m, chunks * counts.max() + 1)
    pi = np.empty(m, np.int32)
    pj = np.empty(m, np.int32)
    k = 0
    for t in range(chunks):
        c = counts[t]
        pi[k:k + c] = out_i[t * share:t * share + c]
        pj[k:k + c] = out_j[t * share:t * share + c]
        k += c
    return pi, pj, m


@numba.njit(cache=True, parallel=True)
def _by_first_index(pi, pj, n, chunks):
    """The pairs reordered by i (a stable counting sort: j keeps its cell order); local.

    The pair kernels then walk particle i's data in memory order and j's within a band,
    instead of jumping across all particles cell by cell: 1.6x faster pair forces. Each of
    ``chunks`` threads counts and places its own run of the pairs; a pair's place is the
    one the serial sort gives it (runs are placed in order within each i).
    """
    m = pi.shape[0]
    count = np.zeros((chunks, n), np.int64)
    for t in numba.prange(chunks):
        lo, hi = chunk(m, t, chunks)
        for p in range(lo, hi):
            count[t, pi[p]] += 1
    place = np.empty((chunks, n), np.int64)
    s = 0
    for i in range(n):
        for t in range(chunks):
            place[t, i] = s
            s += count[t, i]
    oi = np.empty_like(pi)
    oj = np.empty_like(pj)
    for t in numba.prange(chunks):
        lo, hi = chunk(m, t, chunks)
        for p in range(lo, hi):
            q = place[t, pi[p]]
            oi[q] = pi[p]
            oj[q] = pj[p]
            place[t, pi[p]] = q + 1
    return oi, oj


@numba.njit(cache=True, parallel=True)
def _reference_rest(pi, pj, kind, key, ref_keys, ref_rest):
    r0 = np.zeros(pi.shape[0])
    for p in numba.prange(pi.shape[0]):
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
    radius: npt.NDArray[np.float64] | None = None,
) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32], npt.NDArray[np.float64]]:
    """All pairs closer than their search radius among local particles; local.

    Args:
        x: Positions (n, 3) [cm], owned particles first.
        cutoff: Search radius [cm]; with ``radius``, the largest of them.
        num_owned: Particles [0, num_owned) are owned; pairs of two others are skipped.
        kind: CORNER (0) or CENTRE (1) per particle.
        key: Rank-independent particle ids.
        ref_keys: (n, 8) corner keys of centre particles.
        ref_rest: (n, 8) rest distances of those reference pairs [cm].
        radius: Each particle's own search radius [cm] (at most ``cutoff``): a pair is
            taken when closer than the larger of its two (a graded mesh's fine particles
            then list the pairs their own kernel needs, not the coarsest's). None: all
            ``cutoff``.

    Returns:
        (i, j, r0): pair indices with i < j, sorted by i (for memory locality), and each
        pair's reference rest distance (0 for pairs that are not reference nearest
        neighbours).
    """
    if cutoff <= 0:
        raise ValueError(f"cutoff must be positive, got {cutoff}")
    x = np.ascontiguousarray(x, dtype=np.float64)
    if radius is None:
        radius = np.full(x.shape[0], float(cutoff))
    elif not np.all(radius <= cutoff):
        raise ValueError(f"every radius must be at most the cutoff {cutoff}")
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    capacity = 16 * x.shape[0] + 16
    chunks = threads_for(x.shape[0], MIN_PARTICLES_PER_THREAD)
    while True:
        pi, pj, m = _pairs(x, cutoff, radius, num_owned, capacity, chunks)
        if pi.shape[0] == m:
            break
        capacity = m  # compressed debris: more pairs than guessed; enough for any share now
    # (at most a few runs: each holds a count per particle)
    pi, pj = _by_first_index(pi, pj, x.shape[0], min(chunks, MAX_SORT_RUNS))
    return pi, pj, _reference_rest(pi, pj, kind, key, ref_keys, ref_rest)
