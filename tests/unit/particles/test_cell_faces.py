"""Which pairs meet as one corner under numerics.contact_surface = "cell_faces" (no mesh)."""

import numpy as np

from hybrid_fx.particles.cell_faces import NO_TERM, meeting_corners
from hybrid_fx.particles.lattice import CENTRE, CORNER


def test_only_corners_of_two_bodies_that_make_one_whole_corner_are_marked():
    # Particles: 0, 1 face corners (4 cells) of bodies 0 and 1; 2 an edge corner (2 cells)
    # of body 1; 3 an interior corner (8 cells) of body 1; 4 a centre of body 1; 5 a face
    # corner of body 0.
    kind = np.array([CORNER, CORNER, CORNER, CORNER, CENTRE, CORNER], dtype=np.int32)
    nhat = np.array([4.0, 4.0, 2.0, 8.0, 8.0, 4.0])
    body = np.array([0, 1, 1, 1, 1, 0], dtype=np.int64)
    pairs = [(0, 1),  # face on face of another body: 4 + 4 = 8, marked
             (0, 2),  # face on edge: 6, marked
             (0, 3),  # face on an interior corner: 12, kept
             (0, 4),  # corner on a centre: kept
             (0, 5),  # two corners of one body: kept
             (1, 5)]  # marked
    pi = np.array([p[0] for p in pairs], dtype=np.int32)
    pj = np.array([p[1] for p in pairs], dtype=np.int32)
    r0 = np.zeros(len(pairs))
    out = meeting_corners(pi, pj, r0, kind, nhat, body)
    assert out.tolist() == [NO_TERM, NO_TERM, 0.0, 0.0, 0.0, NO_TERM]
    assert r0.tolist() == [0.0] * len(pairs)  # a copy: the list given is not changed


def test_reference_bonds_and_pairs_already_without_a_term_are_left_as_they_are():
    kind = np.array([CORNER, CORNER, CORNER], dtype=np.int32)
    nhat = np.array([4.0, 4.0, 4.0])
    body = np.array([0, 1, 1], dtype=np.int64)
    pi = np.array([0, 1, 0], dtype=np.int32)
    pj = np.array([1, 2, 2], dtype=np.int32)
    r0 = np.array([0.087, -1.0, 0.0])  # a (made-up) bond, a bonded pair, an eq 5 pair
    assert meeting_corners(pi, pj, r0, kind, nhat, body).tolist() == [0.087, -1.0, NO_TERM]
