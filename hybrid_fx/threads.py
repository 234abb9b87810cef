"""numba's threads: how many a rank takes, and how a compiled pass splits its range over them.

One rule for the cores: the ranks (or concurrent runs) on a node share its cores, so each
gets ``cores // ranks`` threads, at least one (OpenMP threads on an oversubscribed core spin
and slow every rank down). ``hybrid-fx run``, a study's runs and the test suite all use it.
"""

from __future__ import annotations

import os

import numba
import numpy as np


def available_cores() -> int:
    """The cores this process may run on (its affinity mask where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def threads_per_rank(ranks: int, cores: int | None = None) -> int:
    """Threads for each of ``ranks`` ranks sharing ``cores`` (default: this process's)."""
    return max(1, (available_cores() if cores is None else cores) // max(1, ranks))


def threads_for(count: int, min_per_thread: int) -> int:
    """Threads for a pass over ``count`` items: numba's, fewer where each would get few."""
    return max(1, min(numba.get_num_threads(), count // min_per_thread))


@numba.njit(cache=True, inline="always")
def chunk(m, t, nt):
    """The range [lo, hi) of thread t of nt over m items."""
    return m * t // nt, m * (t + 1) // nt


#: Entries below which :func:`zeros` leaves the filling to numpy on one thread.
MIN_ENTRIES_TO_FILL_ON_THREADS = 200_000


@numba.njit(cache=True, parallel=True)
def _fill_zero(flat):
    for k in numba.prange(flat.shape[0]):
        flat[k] = 0.0


def zeros(shape: int | tuple[int, ...]) -> np.ndarray:
    """``np.zeros(shape)`` (float64), a large one filled on numba's threads.

    A large array the allocator reuses from its heap is zeroed by one memset; in the
    evaluation's sums that serial fill was a measurable part of a threaded step.
    """
    out = np.empty(shape)
    if out.size < MIN_ENTRIES_TO_FILL_ON_THREADS or numba.get_num_threads() == 1:
        out.fill(0.0)
    else:
        _fill_zero(out.reshape(-1))
    return out


@numba.njit(cache=True, parallel=True)
def _copy_rows(a, out):
    for i in numba.prange(a.shape[0]):
        for c in range(a.shape[1]):
            out[i, c] = a[i, c]


def copy(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 copy of ``a`` (any layout: a column slice, a strided view).

    A large one is copied on numba's threads. The strided copies of the step (positions
    out of the state's (n, 7) rows, a halo's columns) were a serial part of a threaded
    step that two ranks halve (docs/performance.md). The values are copied exactly.
    """
    if (a.size < MIN_ENTRIES_TO_FILL_ON_THREADS or numba.get_num_threads() == 1
            or a.dtype != np.float64 or a.ndim > 2):
        return np.array(a, dtype=np.float64, order="C")
    rows = a.reshape(-1, 1) if a.ndim == 1 else a
    out = np.empty(rows.shape)
    _copy_rows(rows, out)
    return out.reshape(a.shape)
