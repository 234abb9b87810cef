"""The element-particle passes: gathers per element, and the scatter on one or more threads."""

import numba
import numpy as np
import pytest

from hybrid_fx.elements import incidence


def shared_elements(rng, n_elements=12_000, rows=20_000):
    """Random elements of 9 distinct rows each, rows shared among several elements."""
    conn = np.argsort(rng.uniform(size=(n_elements, rows // 100)), axis=1)[:, :9]
    return (conn + rng.integers(0, rows - rows // 100, n_elements)[:, None]).astype(np.int32), rows


def forces(rng, n):
    return (rng.normal(size=(n, 8, 3)), rng.normal(size=(n, 8, 3)), rng.normal(size=(n, 3)),
            rng.uniform(size=n), rng.uniform(size=n), rng.normal(size=n))


def serial_scatter(conn, rows, fs, ft, fc, keep2, keep1, share):
    expected = np.zeros((rows, 4))
    for e in range(conn.shape[0]):
        for k in range(8):
            expected[conn[e, k], :3] += keep2[e] * fs[e, k] + keep1[e] * ft[e, k]
        expected[conn[e, 8], :3] += keep1[e] * fc[e]
        expected[conn[e], 3] += share[e]
    return expected


@pytest.mark.parametrize("threads", [1, 2])
def test_scatter_adds_every_elements_forces_and_shares_to_its_rows(threads):
    # On one thread the sums are those of the loop over the elements, bit for bit; on two,
    # each thread's sums are added at the end: round-off only.
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("numba has one thread here")
    rng = np.random.default_rng(2)
    conn, rows = shared_elements(rng)
    fs, ft, fc, keep2, keep1, share = forces(rng, conn.shape[0])
    expected = serial_scatter(conn, rows, fs, ft, fc, keep2, keep1, share)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        out = np.zeros((rows, 4))
        incidence.scatter_scaled(conn, fs, ft, fc, keep2, keep1, share, out)
        no_share = np.zeros((rows, 4))
        incidence.scatter_scaled(conn, fs, ft, fc, keep2, keep1, np.empty(0), no_share)
    finally:
        numba.set_num_threads(before)
    if threads == 1:
        np.testing.assert_array_equal(out, expected)
    else:
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_array_equal(no_share[:, :3], out[:, :3])
    assert not no_share[:, 3].any()


def test_node_max_takes_the_largest_kept_element_of_each_row():
    rng = np.random.default_rng(3)
    conn, rows = shared_elements(rng, 500, 1000)
    values = rng.uniform(size=conn.shape[0])
    keep = rng.uniform(size=conn.shape[0]) > 0.3
    out = np.zeros((rows, 4))
    incidence.node_max(conn, values, keep, out)
    expected = np.zeros(rows)
    for e in np.flatnonzero(keep):
        expected[conn[e]] = np.maximum(expected[conn[e]], values[e])
    np.testing.assert_array_equal(out[:, 0], expected)


def test_gathers_per_element():
    rng = np.random.default_rng(4)
    conn, rows = shared_elements(rng, 500, 1000)
    xg = rng.normal(size=(rows, 3))
    x, xc = np.empty((conn.shape[0], 8, 3)), np.empty((conn.shape[0], 3))
    incidence.gather_corners(xg, conn, x, xc)
    np.testing.assert_array_equal(x, xg[conn[:, :8]])
    np.testing.assert_array_equal(xc, xg[conn[:, 8]])
    values = rng.normal(size=rows)
    means = np.empty(conn.shape[0])
    incidence.element_means(conn, values, means)
    np.testing.assert_allclose(means, values[conn].sum(axis=1) / 9.0, rtol=0, atol=1e-14)
