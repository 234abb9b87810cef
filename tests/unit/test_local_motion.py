"""The relative-motion bounds of nearby particles: exact per-bin boxes, any rank count."""

import numba
import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

from hybrid_fx import local_motion
from hybrid_fx.local_motion import LocalMotion, sorted_order
from hybrid_fx.particles.neighbours import _cell_keys

WIDTH = 0.1  # cm


def cloud(seed, n=1500):
    """Clustered positions [cm], displacements [cm] and velocities [cm/us] (n, 3) each."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1.0, 1.0, (6, 3))
    x = centres[rng.integers(0, 6, n)] + rng.normal(0.0, 0.15, (n, 3))
    return x, rng.normal(0.0, 0.02, (n, 3)), rng.normal(0.0, 0.5, (n, 3))


def reference_spans(x, d, v, width):
    """Max over pairs of adjacent bins (itself included) of their union boxes' diagonals."""
    cell = np.floor(x / width).astype(np.int64)
    bins: dict[tuple, list[int]] = {}
    for i, c in enumerate(map(tuple, cell)):
        bins.setdefault(c, []).append(i)
    boxes = {c: (d[m].min(0), d[m].max(0), v[m].min(0), v[m].max(0))
             for c, m in ((c, np.array(m)) for c, m in bins.items())}
    disp = speed = 0.0
    for c, (dlo, dhi, vlo, vhi) in boxes.items():
        for off in np.ndindex(3, 3, 3):
            o = boxes.get(tuple(np.array(c) + np.array(off) - 1))
            if o is None:
                continue
            disp = max(disp, np.linalg.norm(np.maximum(dhi, o[1]) - np.minimum(dlo, o[0])))
            speed = max(speed, np.linalg.norm(np.maximum(vhi, o[3]) - np.minimum(vlo, o[2])))
    return disp, speed


def test_sorted_order_sorts_keys_of_any_range():
    rng = np.random.default_rng(3)
    for span in (1, 7, 5000, 1 << 40):
        keys = rng.integers(0, span, 3000, dtype=np.int64) + (1 << 20)
        assert np.all(np.diff(keys[sorted_order(keys)]) >= 0)
    assert sorted_order(np.empty(0, np.int64)).size == 0


@pytest.mark.parametrize("threads", [1, 2])
def test_bin_boxes_are_each_bins_extremes_on_any_thread_count(threads, monkeypatch):
    # Given a cloud whose bins straddle the threads' shares (the rows shuffled), When it is
    # binned on one or two threads, Then each bin's box is the min and max of its own
    # particles' displacements and velocities, exactly, and the whole box that of all.
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("numba has one thread here")
    monkeypatch.setattr(local_motion, "MIN_PARTICLES_PER_THREAD", 100)
    x, d, v = cloud(4, n=3001)
    x_ref = x - d
    keys = _cell_keys(x, WIDTH)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        ukeys, box, whole = local_motion.bin_boxes(keys, x, x_ref, v)
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(ukeys, np.unique(keys))
    disp = x - x_ref
    for b in (0, len(ukeys) // 2, len(ukeys) - 1):
        mine = keys == ukeys[b]
        expected = np.concatenate([disp[mine].min(0), disp[mine].max(0), v[mine].min(0),
                                   v[mine].max(0)])
        np.testing.assert_array_equal(box[b], expected)
    np.testing.assert_array_equal(whole, np.concatenate([x.min(0), x.max(0), v.min(0),
                                                         v.max(0)]))


def test_spans_are_the_union_boxes_of_adjacent_bins_and_bound_every_near_pair():
    # Given a clustered cloud on one rank, When its spans are taken, Then they equal the
    # largest union-box diagonal of two adjacent bins (computed independently), bound
    # every pair closer than the width, and the far speed is the velocity box's diagonal.
    x, d, v = cloud(1)
    d = x - (x - d)  # the displacements as spans will take them
    s = LocalMotion(MPI.COMM_SELF, width=WIDTH).spans(x, x - d, v)
    disp, speed = reference_spans(x, d, v, WIDTH)
    assert s.displacement == pytest.approx(disp, rel=1e-14)
    assert s.near_speed == pytest.approx(speed, rel=1e-14)
    assert s.far_speed == pytest.approx(np.linalg.norm(v.max(0) - v.min(0)), rel=1e-14)
    pairs = np.array(sorted(cKDTree(x).query_pairs(WIDTH)))
    i, j = pairs[:, 0], pairs[:, 1]
    assert np.linalg.norm(d[i] - d[j], axis=1).max() <= s.displacement
    assert np.linalg.norm(v[i] - v[j], axis=1).max() <= s.near_speed


def test_a_body_moving_as_a_whole_has_no_relative_motion_however_far_and_fast():
    x, _, _ = cloud(2)
    shift = np.tile([3.0, -1.0, 0.5], (x.shape[0], 1))
    s = LocalMotion(MPI.COMM_SELF, width=WIDTH).spans(x, x - shift, 0.7 * shift)
    assert s.displacement < 1e-14 and s.near_speed == 0.0 and s.far_speed == 0.0


def test_an_expanding_cloud_moves_little_locally_and_much_globally():
    # Given a cloud expanding homologously (d = e x, v = e' x), When its spans are taken,
    # Then the near bounds are a few bins' worth of the expansion, far below the global.
    x, _, _ = cloud(4)
    s = LocalMotion(MPI.COMM_SELF, width=WIDTH).spans(x, x - 0.01 * x, 0.5 * x)
    reach = 2 * np.sqrt(3) * WIDTH  # two adjacent bins span at most this
    assert s.displacement <= 0.01 * reach
    assert s.near_speed <= 0.5 * reach
    assert s.far_speed > 5 * s.near_speed


def test_spans_on_every_rank_are_those_of_the_whole_set():
    # Given one cloud split between the ranks by a plane and by random dealing (bins then
    # hold particles of several ranks), When each rank takes the spans of its share, Then
    # every rank gets exactly what one rank gets for the whole cloud.
    comm = MPI.COMM_WORLD
    x, d, v = cloud(5)
    whole = LocalMotion(MPI.COMM_SELF, width=WIDTH).spans(x, x - d, v)
    rng = np.random.default_rng(0)
    for owner in (np.minimum((x[:, 0] > 0.2).astype(int), comm.size - 1),
                  rng.integers(0, comm.size, x.shape[0])):
        mine = owner == comm.rank
        s = LocalMotion(comm, width=WIDTH).spans(x[mine], x[mine] - d[mine], v[mine])
        assert s == whole


def test_a_rank_without_particles_takes_part():
    comm = MPI.COMM_WORLD
    x, d, v = cloud(6, n=200)
    mine = slice(None) if comm.rank == 0 else slice(0, 0)
    s = LocalMotion(comm, width=WIDTH).spans(x[mine], x[mine] - d[mine], v[mine])
    assert s == LocalMotion(MPI.COMM_SELF, width=WIDTH).spans(x, x - d, v)


def test_width_must_be_positive():
    with pytest.raises(ValueError, match="width must be positive"):
        LocalMotion(MPI.COMM_SELF, width=0.0)
