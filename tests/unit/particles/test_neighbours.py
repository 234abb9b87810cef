"""Neighbour pairs from the sorted cell list, against a k-d tree's."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from hybrid_fx.particles.neighbours import neighbour_pairs


def pairs_of(x, cutoff, num_owned):
    n = x.shape[0]
    pi, pj, r0 = neighbour_pairs(x, cutoff=cutoff, num_owned=num_owned,
                                 kind=np.zeros(n, np.int32), key=np.arange(n, dtype=np.int64),
                                 ref_keys=np.full((n, 8), -1, np.int64),
                                 ref_rest=np.zeros((n, 8)))
    return pi, pj, r0


@pytest.mark.parametrize("num_owned", [300, 220])
def test_every_pair_within_the_cutoff_once_and_none_beyond(num_owned):
    # Clustered points (dense clumps, sparse strays, negative coordinates), the last ones
    # halo particles: the pairs are the k-d tree's less those of two halo particles.
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.normal(scale=0.05, size=(150, 3)) - 0.3,
                        rng.uniform(-1.0, 1.0, size=(150, 3))])
    cutoff = 0.11
    pi, pj, r0 = pairs_of(x, cutoff, num_owned)
    truth = {(a, b) for a, b in cKDTree(x).query_pairs(cutoff)
             if a < num_owned or b < num_owned}
    found = list(zip(pi.tolist(), pj.tolist(), strict=True))
    assert len(found) == len(set(found))  # each pair once
    assert set(found) == truth and len(truth) > 1000
    assert np.all(pi < pj) and np.all(np.diff(pi) >= 0)  # i < j, sorted by i
    assert np.all(r0 == 0.0)  # no reference pairs given


def test_with_radii_a_pair_is_listed_within_the_larger_of_its_two():
    # Given clustered points with two search radii (a graded mesh's fine and coarse
    # particles), When the pairs are searched with cells of the larger, Then the pairs are
    # exactly those closer than the larger of their two radii; a radius above the cutoff
    # is refused.
    rng = np.random.default_rng(12)
    x = np.concatenate([rng.normal(scale=0.05, size=(200, 3)) - 0.3,
                        rng.uniform(-1.0, 1.0, size=(200, 3))])
    n = x.shape[0]
    radius = np.where(rng.random(n) < 0.3, 0.11, 0.05)
    args = dict(num_owned=n, kind=np.zeros(n, np.int32), key=np.arange(n, dtype=np.int64),
                ref_keys=np.full((n, 8), -1, np.int64), ref_rest=np.zeros((n, 8)))
    pi, pj, _ = neighbour_pairs(x, cutoff=0.11, radius=radius, **args)
    truth = {(a, b) for a, b in cKDTree(x).query_pairs(0.11)
             if np.linalg.norm(x[a] - x[b]) < max(radius[a], radius[b])}
    found = set(zip(pi.tolist(), pj.tolist(), strict=True))
    assert found == truth and len(found) == pi.size
    assert len(truth) < 0.8 * len(cKDTree(x).query_pairs(0.11))  # fewer than one radius
    with pytest.raises(ValueError, match="at most the cutoff"):
        neighbour_pairs(x, cutoff=0.1, radius=radius, **args)


def test_pairs_across_cell_faces_edges_and_corners():
    # Points on a grid of the cutoff's size, nudged across cell boundaries: pairs whose
    # cells meet at a face, an edge or a corner are all found.
    g = np.arange(-3, 4) * 0.1
    x = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    x = x + np.random.default_rng(8).uniform(-0.04, 0.04, size=x.shape)
    pi, pj, _ = pairs_of(x, 0.1, len(x))
    assert set(zip(pi.tolist(), pj.tolist(), strict=True)) == cKDTree(x).query_pairs(0.1)


def test_the_list_is_the_same_in_one_run_or_split_into_thread_runs():
    # Given clustered points (runs of unequal cells), When the pair search and the sort by
    # first index run as one run and as three (the threads' runs), and with an output guess
    # too small for any run, Then the lists are the same, pair for pair and in order.
    from hybrid_fx.particles.neighbours import _by_first_index, _pairs

    rng = np.random.default_rng(11)
    x = np.ascontiguousarray(np.concatenate([rng.normal(scale=0.05, size=(900, 3)),
                                             rng.uniform(-0.6, 0.6, size=(600, 3))]))
    n = x.shape[0]
    one = _pairs(x, 0.08, np.full(n, 0.08), 1300, 200 * n, 1)
    three = _pairs(x, 0.08, np.full(n, 0.08), 1300, 200 * n, 3)
    assert one[2] == three[2] == one[0].size > 50 * n
    assert np.array_equal(one[0], three[0]) and np.array_equal(one[1], three[1])
    short = _pairs(x, 0.08, np.full(n, 0.08), 1300, 100, 3)  # overflows: a count to retry
    assert short[0].size == 0 and short[2] > one[2]
    retried = _pairs(x, 0.08, np.full(n, 0.08), 1300, short[2], 3)
    assert np.array_equal(retried[0], one[0]) and np.array_equal(retried[1], one[1])
    sorted_one = _by_first_index(one[0], one[1], n, 1)
    sorted_three = _by_first_index(one[0], one[1], n, 3)
    assert all(np.array_equal(a, b) for a, b in zip(sorted_one, sorted_three, strict=True))
    assert np.all(np.diff(sorted_one[0]) >= 0)
