"""How far and how fast nearby particles move relative to each other; collective.

The neighbour lists stay valid while no two particles *within the kernel reach of each
other* have moved more than the skin relative to each other since the lists were built, and
a step must not let two nearby particles close by more than half the skin (the skin travel
bound of :mod:`hybrid_fx.step_bounds`). Both ask about nearby pairs only. A bound over all
pairs (the span of every displacement or velocity) is what a debris cloud spreading into
vacuum drives up, though its neighbours hardly move relative to each other: in the
Piekutowski shot that global form rebuilt the lists every 2.6 steps and set 716 of its 1,712
steps (docs/performance.md).

:class:`LocalMotion` bins the owned particles on a global grid of cubes of side ``width``
(at least the kernel reach) at their current positions and keeps, per bin, the bounding boxes
of its particles' displacements and velocities. Two particles within ``width`` of each other
lie in the same or adjacent bins, so the diagonal of the union of two adjacent bins' boxes
bounds their relative displacement and speed. Ranks exchange the boxes of the bins near each
other's particles (the same bin may hold particles of several ranks: its boxes are merged),
so the answer is the same on any number of ranks. Pairs farther apart than ``width`` are
bounded by the diagonal of the global velocity box. Every operation is a min, a max or the
same arithmetic on the same numbers: the results do not depend on the partition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.halo import alltoallv_rows
from hybrid_fx.particles.neighbours import _BITS, _cell_keys
from hybrid_fx.threads import chunk, threads_for

#: Columns of a bin's box: displacement min (3) and max (3), velocity min (3) and max (3).
BOX_WIDTH = 12

#: Particles below which a thread's share of the binning is not worth its start.
MIN_PARTICLES_PER_THREAD = 20_000


@dataclass(frozen=True)
class MotionSpans:
    """Global bounds on relative motion (every rank gets the same).

    Attributes:
        displacement: Largest relative displacement of two particles within ``width`` of
            each other [cm].
        near_speed: Largest relative speed of two particles within ``width`` [cm/us].
        far_speed: Largest relative speed of any two particles [cm/us].
    """

    displacement: float
    near_speed: float
    far_speed: float


@numba.njit(cache=True)
def _fields(k):
    hi = (1 << _BITS) - 1
    return (k >> (2 * _BITS)) & hi, (k >> _BITS) & hi, k & hi


@numba.njit(cache=True)
def sorted_order(keys):
    """The permutation that sorts bin keys (LSD radix sort of their dense index); local.

    The keys' cells are numbered densely within their bounding range (the same order as
    the keys), then sorted 11 bits a pass: a few linear passes, where a comparison sort of
    the shot's 20k keys took 2 ms.
    """
    n = keys.shape[0]
    order = np.arange(n)
    if n < 2:
        return order
    lo = np.full(3, 1 << 62)
    hi = np.zeros(3, np.int64)
    for i in range(n):
        f = _fields(keys[i])
        for c in range(3):
            lo[c] = min(lo[c], f[c])
            hi[c] = max(hi[c], f[c])
    ny, nz = hi[1] - lo[1] + 1, hi[2] - lo[2] + 1
    dense = np.empty(n, np.int64)
    for i in range(n):
        f = _fields(keys[i])
        dense[i] = ((f[0] - lo[0]) * ny + (f[1] - lo[1])) * nz + (f[2] - lo[2])
    top = (hi[0] - lo[0] + 1) * ny * nz
    radix = 1 << 11
    other = np.empty(n, np.int64)
    count = np.empty(radix + 1, np.int64)
    shift = 0
    while (1 << shift) < top:
        count[:] = 0
        for a in range(n):
            count[((dense[order[a]] >> shift) & (radix - 1)) + 1] += 1
        for r in range(radix):
            count[r + 1] += count[r]
        for a in range(n):
            digit = (dense[order[a]] >> shift) & (radix - 1)
            other[count[digit]] = order[a]
            count[digit] += 1
        order, other = other, order
        shift += 11
    return order


@numba.njit(cache=True)
def _chunk_boxes(keys, x, x_ref, v, ukeys, box, extent):
    """:func:`bin_boxes` of rows on one thread, into ``ukeys``, ``box``, ``extent``; the count."""
    n = keys.shape[0]
    for c in range(3):
        extent[c] = extent[6 + c] = np.inf
        extent[3 + c] = extent[9 + c] = -np.inf
    for i in range(n):
        for c in range(3):
            extent[c] = min(extent[c], x[i, c])
            extent[3 + c] = max(extent[3 + c], x[i, c])
            extent[6 + c] = min(extent[6 + c], v[i, c])
            extent[9 + c] = max(extent[9 + c], v[i, c])
    order = sorted_order(keys)
    b = -1
    for a in range(n):
        i = order[a]
        if b < 0 or keys[i] != ukeys[b]:
            b += 1
            ukeys[b] = keys[i]
            for c in range(3):
                box[b, c] = box[b, 3 + c] = x[i, c] - x_ref[i, c]
                box[b, 6 + c] = box[b, 9 + c] = v[i, c]
        else:
            for c in range(3):
                d = x[i, c] - x_ref[i, c]
                box[b, c] = min(box[b, c], d)
                box[b, 3 + c] = max(box[b, 3 + c], d)
                box[b, 6 + c] = min(box[b, 6 + c], v[i, c])
                box[b, 9 + c] = max(box[b, 9 + c], v[i, c])
    return b + 1


@numba.njit(cache=True, parallel=True)
def _boxes_by_chunk(keys, x, x_ref, v, nt):
    """Each of nt threads bins its contiguous share of the rows; local."""
    n = keys.shape[0]
    ukeys = np.empty(n, np.int64)
    box = np.empty((n, BOX_WIDTH))
    extent = np.empty((nt, 12))
    count = np.zeros(nt, np.int64)
    for t in numba.prange(nt):
        lo, hi = chunk(n, t, nt)
        count[t] = _chunk_boxes(keys[lo:hi], x[lo:hi], x_ref[lo:hi], v[lo:hi], ukeys[lo:hi],
                                box[lo:hi], extent[t])
    return ukeys, box, extent, count


def bin_boxes(keys: npt.NDArray[np.int64], x: npt.NDArray[np.float64],
              x_ref: npt.NDArray[np.float64], v: npt.NDArray[np.float64]
              ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per occupied bin, the boxes of its particles' displacements and velocities; local.

    Args:
        keys: Each particle's bin key (n,).
        x: Positions (n, 3) [cm].
        x_ref: Positions the displacements d = x - x_ref are taken from (n, 3) [cm].
        v: Velocities (n, 3) [cm/us].

    Returns:
        The sorted unique keys (b,), their boxes (b, 12): d min, d max, v min, v max; and
        the boxes of all positions and velocities (12,): x min, x max, v min, v max (empty:
        +inf lows, -inf highs).

    The rows are binned in contiguous shares on numba's threads (the sort is a serial
    pass that two ranks halve), whose bins are then merged: every result is a min or a
    max of the same numbers, so it does not depend on the thread count.
    """
    n = keys.shape[0]
    nt = threads_for(n, MIN_PARTICLES_PER_THREAD)
    ukeys, box, extent, count = _boxes_by_chunk(keys, x, x_ref, v, nt)
    out_keys, out_box = ukeys[:count[0]].copy(), box[:count[0]].copy()
    for t in range(1, nt):
        lo = chunk(n, t, nt)[0]  # thread t's bins start where its rows do
        out_keys, out_box, _ = merge_boxes(out_keys, out_box, ukeys[lo:lo + count[t]],
                                           box[lo:lo + count[t]])
    lows, highs = [0, 1, 2, 6, 7, 8], [3, 4, 5, 9, 10, 11]
    whole = np.empty(12)
    whole[lows] = extent[:, lows].min(axis=0)
    whole[highs] = extent[:, highs].max(axis=0)
    return out_keys, out_box, whole


@numba.njit(cache=True)
def merge_boxes(own, own_box, keys, box):
    """Own sorted unique bins united with others' (equal keys: boxes merged); local.

    Returns:
        The sorted unique keys, their boxes, and where each own key lies among them.
    """
    order = np.argsort(keys)  # the few bins near other ranks
    n, m = own.shape[0], keys.shape[0]
    ukeys = np.empty(n + m, np.int64)
    out = np.empty((n + m, BOX_WIDTH))
    where = np.empty(n, np.int64)
    b = -1
    a = q = 0
    while a < n or q < m:
        take_own = q >= m or (a < n and own[a] <= keys[order[q]])
        k = own[a] if take_own else keys[order[q]]
        row = own_box[a] if take_own else box[order[q]]
        if b < 0 or k != ukeys[b]:
            b += 1
            ukeys[b] = k
            out[b] = row
        else:
            for c in (0, 1, 2, 6, 7, 8):
                out[b, c] = min(out[b, c], row[c])
                out[b, c + 3] = max(out[b, c + 3], row[c + 3])
        if take_own:
            where[a] = b
            a += 1
        else:
            q += 1
    return ukeys[:b + 1].copy(), out[:b + 1].copy(), where


@numba.njit(cache=True)
def _union_span2(box, a, b, lo):
    """Squared diagonal of the union of rows a and b's boxes in columns lo..lo+5."""
    s = 0.0
    for c in range(lo, lo + 3):
        span = max(box[a, c + 3], box[b, c + 3]) - min(box[a, c], box[b, c])
        s += span * span
    return s


@numba.njit(cache=True)
def adjacent_spans(where, keys, box):
    """Largest relative displacement and speed over the bins next to given bins; local.

    Args:
        where: Increasing rows of ``keys`` whose neighbourhoods are searched (this rank's
            occupied bins).
        keys: Sorted unique keys of every bin known here (own ones included).
        box: Their merged boxes (b, 12).

    Returns:
        (displacement [cm], speed [cm/us]): maxima of the union boxes' diagonals over every
        given bin and each neighbour of it ahead in key order (itself included): every
        adjacent pair once, checked where its first bin is occupied.
    """
    # The bins along z of one column (dx, dy) are consecutive keys, and as the given keys
    # increase so does each column's first: one pointer per column walks the keys once.
    # Ahead of (cx, cy, cz): itself and cz + 1, then the columns (0, 1), (1, -1), (1, 0)
    # and (1, 1) at cz - 1 .. cz + 1. (A neighbour off the grid's edge can alias another
    # bin there: that only adds a pair, and positions that far out are a blow-up's.)
    start = np.array([0, (1 << _BITS) - 1, (1 << (2 * _BITS)) - (1 << _BITS) - 1,
                      (1 << (2 * _BITS)) - 1, (1 << (2 * _BITS)) + (1 << _BITS) - 1])
    length = np.array([1, 2, 2, 2, 2])
    ptr = np.zeros(5, np.int64)
    nk = keys.shape[0]
    disp2 = 0.0
    speed2 = 0.0
    for a in where:
        k = keys[a]
        for q in range(5):
            first = k + start[q]
            p = ptr[q]
            while p < nk and keys[p] < first:
                p += 1
            ptr[q] = p
            while p < nk and keys[p] <= first + length[q]:
                disp2 = max(disp2, _union_span2(box, a, p, 0))
                speed2 = max(speed2, _union_span2(box, a, p, 6))
                p += 1
    return np.sqrt(disp2), np.sqrt(speed2)


@numba.njit(cache=True)
def near_box(keys, width, lo, hi):
    """Which bins are, or touch, a bin that a point of the box [lo, hi] may lie in; local."""
    out = np.zeros(keys.shape[0], np.bool_)
    for a in range(keys.shape[0]):
        f = _fields(keys[a])
        inside = True
        for c in range(3):
            corner = (f[c] - (1 << (_BITS - 1))) * width
            if corner + width < lo[c] - width or corner > hi[c] + width:
                inside = False
        out[a] = inside
    return out


class LocalMotion:
    """Relative motion of nearby particles, from per-bin boxes shared between ranks.

    Args:
        comm: Communicator of the particle set.
        width: Side of the bins [cm]; pairs closer than it are "near" (at least the
            kernel reach for the neighbour lists' test).
    """

    def __init__(self, comm: MPI.Comm, *, width: float):
        if not width > 0.0:
            raise ValueError(f"width must be positive, got {width}")
        self.comm = comm
        self.width = float(width)

    def spans(self, x: npt.NDArray[np.float64], x_ref: npt.NDArray[np.float64],
              v: npt.NDArray[np.float64]) -> MotionSpans:
        """The global bounds for owned positions x, displacements from x_ref, velocities v.

        All three (n, 3): [cm], [cm] and [cm/us].

        Collective: an allgather of each rank's box, an exchange of the bins near other
        ranks (more than one rank) and one reduction.
        """
        comm, w = self.comm, self.width
        x = np.ascontiguousarray(x)
        # Each rank's position box and velocity box go to every rank.
        keys, box, mine = bin_boxes(_cell_keys(x, w), x, x_ref, v)
        every = np.empty((comm.size, 12))
        comm.Allgather(mine, every)
        vlo, vhi = every[:, 6:9].min(axis=0), every[:, 9:12].max(axis=0)
        far = float(np.sqrt(np.sum((vhi - vlo) ** 2))) if np.all(vhi >= vlo) else 0.0
        all_keys, all_box, where = keys, box, np.arange(keys.shape[0])
        if comm.size > 1:
            all_keys, all_box, where = self._with_near_bins(keys, box, every)
        disp, near = adjacent_spans(where, all_keys, all_box)
        out = np.empty(2)
        comm.Allreduce(np.array([disp, near]), out, op=MPI.MAX)
        return MotionSpans(displacement=float(out[0]), near_speed=float(out[1]),
                           far_speed=far)

    def _with_near_bins(self, keys: npt.NDArray[np.int64], box: npt.NDArray[np.float64],
                        every: npt.NDArray[np.float64]
                        ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64],
                                   npt.NDArray[np.int64]]:
        """Own bins plus the other ranks' bins next to them, merged; collective."""
        comm, rank = self.comm, self.comm.rank
        blocks = []
        for q in range(comm.size):
            lo, hi = every[q, 0:3], every[q, 3:6]
            if q == rank or not np.all(hi >= lo) or keys.size == 0:
                blocks.append(np.empty((0, 1 + BOX_WIDTH)))
                continue
            near = near_box(keys, self.width, lo, hi)
            blocks.append(np.column_stack([keys[near].view(np.float64), box[near]]))
        recv = np.concatenate(alltoallv_rows(comm, blocks))
        got_keys = np.ascontiguousarray(recv[:, 0]).view(np.int64)
        return merge_boxes(keys, box, got_keys, np.ascontiguousarray(recv[:, 1:]))
