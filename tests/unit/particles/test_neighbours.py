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


def test_pairs_across_cell_faces_edges_and_corners():
    # Points on a grid of the cutoff's size, nudged across cell boundaries: pairs whose
    # cells meet at a face, an edge or a corner are all found.
    g = np.arange(-3, 4) * 0.1
    x = np.array(np.meshgrid(g, g, g)).reshape(3, -1).T
    x = x + np.random.default_rng(8).uniform(-0.04, 0.04, size=x.shape)
    pi, pj, _ = pairs_of(x, 0.1, len(x))
    assert set(zip(pi.tolist(), pj.tolist(), strict=True)) == cKDTree(x).query_pairs(0.1)
