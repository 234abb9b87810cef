"""The thread rules: cores shared among ranks, short passes on one thread, exact chunks, copies."""

import numba
import numpy as np
import pytest

from hybrid_fx.threads import (
    MIN_ENTRIES_TO_FILL_ON_THREADS,
    chunk,
    copy,
    threads_for,
    threads_per_rank,
)


def test_ranks_share_the_cores_and_each_gets_at_least_one_thread():
    assert threads_per_rank(2, 8) == 4
    assert threads_per_rank(3, 8) == 2  # what is left over stays idle, never oversubscribed
    assert threads_per_rank(4, 2) == 1
    assert threads_per_rank(1) >= 1


def test_short_passes_run_on_one_thread():
    assert threads_for(10, min_per_thread=100) == 1
    assert threads_for(10**9, min_per_thread=100) == numba.get_num_threads()


def test_chunks_cover_the_range_once_in_order():
    for m, nt in ((10, 3), (7, 7), (5, 8), (100_003, 4)):
        bounds = [chunk(m, t, nt) for t in range(nt)]
        assert bounds[0][0] == 0 and bounds[-1][1] == m
        assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:], strict=False))
        sizes = np.diff(np.array(bounds), axis=1).ravel()
        assert sizes.min() >= 0 and sizes.max() - sizes.min() <= 1


@pytest.mark.parametrize("threads", [1, 2])
def test_copy_gives_a_contiguous_exact_copy_of_any_view(threads):
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("numba has one thread here")
    rng = np.random.default_rng(5)
    y = rng.standard_normal((MIN_ENTRIES_TO_FILL_ON_THREADS // 3 + 7, 7))
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        for view in (y, y[:, :3], y[:, 6], y[::2, 3:6], y[:10, :3]):
            out = copy(view)
            assert out.flags.c_contiguous and out.shape == view.shape
            np.testing.assert_array_equal(out, view)
            assert not np.shares_memory(out, y)
    finally:
        numba.set_num_threads(before)
