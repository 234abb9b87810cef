"""Contact at the bodies' cell faces (numerics.contact_surface = "cell_faces"); local.

A body's boundary corner particle carries the share of the cells it belongs to (1/16 of each
cell's mass per cell, :mod:`hybrid_fx.particles.lattice`): a plate's face corner has four
cells and half an interior corner's mass. Two bodies whose cell faces touch therefore have
two half layers of corners that, in the continuum, are one layer of whole corners. With
eq 5 between every pair of particles of different bodies, contact starts when those corners
are 2 h apart (0.87 of a cell before the cells touch) and the two half layers must then be
pressed into each other against eq 5: the faces creep, the viscosity of their pairs heats
them (docs/method.md, "The cause, traced"), and a thin flyer's pulse is stretched into a
long, soft ramp (docs/elements.md).

Here, a pair of corner particles of different bodies whose cells number at most eight
together (n_i + n_j <= 8: together no more than one whole corner) takes no eq 5 term, so
such corners may close to coincidence as the cells' faces do; each body's centres and the
other corners then meet them through eq 5 as before. The rule reads only reference data
(kind, reference bond count, body), so the energy stays a smooth function of the positions
(the forces are still its exact gradient) and it does not depend on the ranks.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from hybrid_fx.particles.lattice import CORNER

#: Reference bonds (cells) of one whole corner: a BCC corner's eight cell centres.
WHOLE_CORNER = 8.0

#: The ``r0`` mark of a pair that takes neither eq 4 nor eq 5 (as
#: :func:`hybrid_fx.particles.deformation.bonded_pairs` marks bonded non-reference pairs).
NO_TERM = -1.0


@numba.njit(cache=True, error_model="numpy")
def _mark(pi, pj, r0, kind, nhat, body, out):
    for p in range(pi.shape[0]):
        i, j = pi[p], pj[p]
        if (r0[p] == 0.0 and body[i] != body[j] and kind[i] == CORNER and kind[j] == CORNER
                and nhat[i] + nhat[j] <= WHOLE_CORNER):
            out[p] = NO_TERM


def meeting_corners(pi: npt.NDArray[np.int32], pj: npt.NDArray[np.int32],
                    r0: npt.NDArray[np.float64], kind: npt.NDArray[np.int32],
                    nhat: npt.NDArray[np.float64], body: npt.NDArray[np.int64]
                    ) -> npt.NDArray[np.float64]:
    """``r0`` with the pairs of corners that may meet as one marked :data:`NO_TERM`.

    Args:
        pi: First particle of each pair (local index).
        pj: Second particle of each pair.
        r0: Rest distance of each pair [cm]: > 0 reference bonds, 0 eq 5 pairs, < 0 pairs
            with neither term.
        kind: CORNER or CENTRE per local particle.
        nhat: Reference bonds (cells, for a corner) per local particle.
        body: Body index per local particle.

    Returns:
        A copy of ``r0`` in which every eq 5 pair of two corners of different bodies with
        nhat_i + nhat_j <= 8 reads :data:`NO_TERM`.
    """
    out = r0.copy()
    _mark(pi, pj, r0, kind, nhat, body, out)
    return out
