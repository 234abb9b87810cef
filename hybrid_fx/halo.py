"""The one place where particles cross ranks: the spatial halo.

Contacts are not mesh neighbours, so each rank needs copies of the other ranks' particles
that lie within the interaction reach of its own. :meth:`SpatialHalo.build` decides, from
the current positions, which owned particles each other rank needs:

1. ranks exchange the bounding boxes of their owned particles (allgather of 6 numbers);
2. each rank sends the ranks whose box comes within ``reach`` the keys of its occupied bins
   (cubes of side ``reach`` on one global grid) near that rank;
3. each rank then sends a neighbour every owned particle whose bin touches (27-neighbourhood)
   one of that neighbour's occupied bins.

So the halo is a layer about one to two bins thick along the partition boundary, not a copy
of everything. :meth:`SpatialHalo.exchange` then moves any per-particle array along those
lists (owned rows in, halo rows out). Both are collective on the communicator.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.particles.neighbours import _BITS, _cell_keys


@numba.njit(cache=True)
def _touches(key, bins):
    """Whether one of the 27 bins around ``key`` (itself included) is in sorted ``bins``."""
    hi = (1 << _BITS) - 1
    cx, cy, cz = (key >> (2 * _BITS)) & hi, (key >> _BITS) & hi, key & hi
    for nx in range(max(cx - 1, 0), min(cx + 1, hi) + 1):
        for ny in range(max(cy - 1, 0), min(cy + 1, hi) + 1):
            for nz in range(max(cz - 1, 0), min(cz + 1, hi) + 1):
                near = (nx << (2 * _BITS)) | (ny << _BITS) | nz
                p = np.searchsorted(bins, near)
                if p < bins.shape[0] and bins[p] == near:
                    return True
    return False


@numba.njit(cache=True)
def _near_bins(keys, bins):
    """Which bin keys have one of their 27 neighbour bins (themselves included) in ``bins``.

    ``bins`` sorted; a neighbour off the key grid's range is none. Local, compiled: one
    binary search per neighbour.
    """
    out = np.zeros(keys.shape[0], np.bool_)
    for a in range(keys.shape[0]):
        out[a] = _touches(keys[a], bins)
    return out


class SpatialHalo:
    """Copies of other ranks' particles within ``reach`` of this rank's owned particles.

    Args:
        comm: Communicator of the particle set.
        reach: Interaction reach [cm] (kernel support plus Verlet skin).
    """

    def __init__(self, comm: MPI.Comm, *, reach: float):
        if reach <= 0:
            raise ValueError(f"reach must be positive, got {reach}")
        self.comm = comm
        self.reach = float(reach)
        self._send: list[npt.NDArray[np.int64]] = [np.empty(0, np.int64)] * comm.size
        self._recv_counts = np.zeros(comm.size, dtype=np.int64)

    @property
    def num_ghosts(self) -> int:
        """Number of halo particles on this rank."""
        return int(self._recv_counts.sum())

    @property
    def num_sent(self) -> int:
        """Number of owned particle copies this rank sends (summed over destinations)."""
        return int(sum(s.size for s in self._send))

    def build(self, x: npt.NDArray[np.float64]) -> None:
        """Decide the send lists from the owned positions ``x`` (n, 3); collective."""
        comm, size, rank = self.comm, self.comm.size, self.comm.rank
        if size == 1:
            return
        lo = x.min(axis=0) if len(x) else np.full(3, np.inf)
        hi = x.max(axis=0) if len(x) else np.full(3, -np.inf)
        boxes = np.array(comm.allgather(np.concatenate([lo, hi])))
        r = self.reach
        # The occupied bins, and each owned particle's (the send lists are decided per bin).
        keys, bin_of = np.unique(_cell_keys(np.ascontiguousarray(x), r), return_inverse=True) \
            if len(x) else (np.empty(0, np.int64), np.empty(0, np.int64))
        mask = (1 << _BITS) - 1
        centres = (np.stack([(keys >> (2 * _BITS)) & mask, (keys >> _BITS) & mask,
                             keys & mask], axis=1) - (1 << (_BITS - 1)) + 0.5) * r
        outgoing = []
        for q in range(size):
            if q == rank or not np.all(np.isfinite(boxes[q])):
                outgoing.append(np.empty(0, np.int64))
                continue
            near = np.all((centres >= boxes[q, :3] - 2 * r) & (centres <= boxes[q, 3:] + 2 * r),
                          axis=1)
            outgoing.append(keys[near])
        incoming = alltoallv_rows(comm, outgoing)
        send = []
        for q in range(size):
            bins = np.sort(incoming[q])
            if bins.size == 0 or keys.size == 0:
                send.append(np.empty(0, np.int64))
                continue
            # An owned particle goes to q when its bin touches one of q's occupied bins.
            send.append(np.flatnonzero(_near_bins(keys, bins)[bin_of]).astype(np.int64))
        self._send = send
        self._recv_counts = np.array(comm.alltoall([s.size for s in send]), dtype=np.int64)

    def exchange(self, owned: npt.NDArray) -> npt.NDArray:
        """Halo rows of a per-particle array: owned rows (n, ...) in, (num_ghosts, ...) out.

        Collective. Rows arrive grouped by source rank, in the order of the send lists.
        """
        if self.comm.size == 1:
            return owned[:0].copy()
        blocks = [np.ascontiguousarray(owned[s]) for s in self._send]
        return np.concatenate(alltoallv_rows(self.comm, blocks, self._recv_counts))

    def exchange_columns(self, columns: list[npt.NDArray[np.float64]]
                         ) -> npt.NDArray[np.float64]:
        """Halo rows of several 2-D owned arrays (n, w_k) at once, side by side; collective.

        The same as :meth:`exchange` of their column stack, (num_ghosts, sum w_k), but only
        the rows sent are copied.
        """
        width = sum(c.shape[1] for c in columns)
        if self.comm.size == 1:
            return np.empty((0, width))
        blocks = [np.concatenate([c[s] for c in columns], axis=1) if s.size else
                  np.empty((0, width)) for s in self._send]
        return np.concatenate(alltoallv_rows(self.comm, blocks, self._recv_counts))


def alltoallv_rows(comm: MPI.Comm, blocks: list[np.ndarray],
                   rcounts: np.ndarray | None = None) -> list[np.ndarray]:
    """Send blocks[q] (rows of one shape and dtype) to rank q; what each rank sent here.

    Collective. ``rcounts``: the rows each rank sends here, where known (a halo's own
    lists); None exchanges them first.
    """
    counts = np.array([b.shape[0] for b in blocks], dtype=np.int64)
    if rcounts is None:
        rcounts = np.empty(comm.size, dtype=np.int64)
        comm.Alltoall(counts, rcounts)
    tail = blocks[0].shape[1:] if blocks else ()
    width = int(np.prod(tail)) if tail else 1
    dtype = blocks[0].dtype
    sendbuf = np.ascontiguousarray(np.concatenate(blocks)) if counts.sum() else \
        np.empty((0, *tail), dtype)
    recvbuf = np.empty((int(rcounts.sum()), *tail), dtype)
    sc, rc = counts * width, rcounts * width
    sd = np.concatenate([[0], np.cumsum(sc)[:-1]])
    rd = np.concatenate([[0], np.cumsum(rc)[:-1]])
    comm.Alltoallv([sendbuf, (sc, sd)], [recvbuf, (rc, rd)])
    return np.split(recvbuf, np.cumsum(rcounts)[:-1])
