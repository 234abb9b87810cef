"""Owned plus halo particles and their pair list: what every evaluation reads.

A :class:`Neighbourhood` keeps, for one rank, the static columns of its owned particles and
of the halo copies it holds of other ranks' particles (the spatial halo of
:mod:`hybrid_fx.halo`), and the pairs closer than the kernel reach plus a Verlet skin. It
rebuilds both when two particles near each other may have moved more than the skin relative
to each other since the last build (decided together by all ranks, from the per-bin boxes of
:mod:`hybrid_fx.local_motion`: a debris cloud spreading into vacuum moves its particles far
from one another but hardly from their neighbours). The same boxes give the skin travel
bound on the step. Local arrays are owned rows first, then halo rows.

Collective methods are marked; the arrays themselves are local.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.halo import SpatialHalo
from hybrid_fx.local_motion import LocalMotion, MotionSpans
from hybrid_fx.particles.lattice import ParticleSet
from hybrid_fx.particles.neighbours import neighbour_pairs

#: Verlet skin as a fraction of the kernel reach.
SKIN_FRACTION = 0.25
#: Side of the bins of the relative-motion test as a multiple of the kernel reach: pairs
#: farther apart than it are bounded by the global velocity box, which then allows a step
#: (reach + skin / 2) / far speed instead of (skin / 2) / near speed.
MOTION_BIN_FACTOR = 2.0


class Neighbourhood:
    """Local (owned + halo) particle columns and the pair list of one rank.

    Args:
        comm: Communicator of the particle set.
        particles: This rank's owned particles.
        cv: Specific heat of each owned particle [Mbar cm3/(g kK)].
        usable: Per owned particle, a flag carried to the halo with the static columns
            (the deformation-gradient density's usable stencils).
    """

    def __init__(self, comm: MPI.Comm, particles: ParticleSet, *,
                 cv: npt.NDArray[np.float64], usable: npt.NDArray[np.bool_]):
        self.comm = comm
        self.particles = particles
        self.cv = cv
        self.usable = usable
        reach = max(2.0 * float(particles.h.max(initial=0.0)),
                    float(particles.ref_rest.max(initial=0.0)))
        #: The largest interaction distance of any pair [cm] (global).
        self.kernel_reach = comm.allreduce(reach, op=MPI.MAX)
        #: How far two particles may move relative to each other before the lists are
        #: rebuilt [cm].
        self.skin = SKIN_FRACTION * self.kernel_reach
        self.halo = SpatialHalo(comm, reach=self.kernel_reach + self.skin)
        self.motion = LocalMotion(comm, width=MOTION_BIN_FACTOR * self.kernel_reach)
        #: The skin travel bound [us] at the last :meth:`update` given velocities: no two
        #: particles close by more than half the skin within a step of that length.
        self.travel_step = np.inf
        self._x_built: npt.NDArray[np.float64] | None = None
        self.need_pairs = True
        self.rebuilds = 0
        self.max_halo = 0
        self.pi = self.pj = np.zeros(0, dtype=np.int32)
        self.r0 = np.zeros(0)

    @property
    def size_local(self) -> int:
        """Number of owned particles."""
        return self.particles.size_local

    @property
    def num_ghosts(self) -> int:
        """Number of halo particles held now."""
        return self.halo.num_ghosts

    def invalidate(self) -> None:
        """Force a rebuild at the next :meth:`update` (e.g. after the radii changed)."""
        self._x_built = None

    def update(self, x: npt.NDArray[np.float64],
               v: npt.NDArray[np.float64] | None = None) -> bool:
        """Rebuild the halo and mark the pairs stale if a particle moved too far; collective.

        Args:
            x: Owned positions (n, 3) [cm].
            v: Owned velocities (n, 3) [cm/us]; given, :attr:`travel_step` is set from them.

        Returns:
            Whether it rebuilt.
        """
        spans = self.motion.spans(x, x if self._x_built is None else self._x_built,
                                  np.zeros_like(x) if v is None else v)
        if v is not None:
            self.travel_step = self.travel_bound(spans)
        # The lists hold every pair within reach while no two particles within reach of
        # each other have moved apart or together by more than the skin since the build.
        if self._x_built is not None and not spans.displacement > self.skin:
            return False
        self._rebuild(x)
        return True

    def travel_bound(self, spans: MotionSpans) -> float:
        """The longest step [us] in which no pair closes to deeper than skin/2 inside reach.

        Pairs within the motion bins' width close by at most their near speed times the
        step, which is held to half the skin (as a body meeting one at rest was before);
        pairs farther apart must close by the width less the reach plus half the skin.
        """
        near = 0.5 * self.skin / spans.near_speed if spans.near_speed > 0.0 else np.inf
        far_gap = self.motion.width - self.kernel_reach + 0.5 * self.skin
        far = far_gap / spans.far_speed if spans.far_speed > 0.0 else np.inf
        return float(min(near, far))

    def _rebuild(self, x: npt.NDArray[np.float64]) -> None:
        ps, h = self.particles, self.halo
        h.build(x)
        static = np.column_stack([ps.mass, ps.rho0, ps.h, ps.nhat, self.cv, ps.x, self.usable])
        lf = np.concatenate([static, h.exchange(static)])
        #: Contiguous local columns mass, rho0, h, nhat, c_v (made once per rebuild).
        self.columns = tuple(np.ascontiguousarray(lf[:, k]) for k in range(5))
        #: Local reference positions (n_local, 3) [cm].
        self.x0 = np.ascontiguousarray(lf[:, 5:8])
        #: Local usable-stencil flags.
        self.usable_local = lf[:, 8] > 0.5
        ints = np.column_stack([ps.kind.astype(np.int64), ps.key, ps.material.astype(np.int64),
                                ps.body.astype(np.int64)])
        li = np.concatenate([ints, h.exchange(ints)])
        self.kind = np.ascontiguousarray(li[:, 0].astype(np.int32))
        self.key = np.ascontiguousarray(li[:, 1])
        self.body = np.ascontiguousarray(li[:, 3])
        self._ref_keys = np.concatenate([ps.ref_keys, h.exchange(ps.ref_keys)])
        self._ref_rest = np.concatenate([ps.ref_rest, h.exchange(ps.ref_rest)])
        #: Each local particle's interaction reach R_i = max(2 h_i, its reference bonds'
        #: rest lengths) [cm]; a pair's is the larger of its two, and the lists hold the
        #: pairs closer than that plus the skin.
        self.reach_local = np.maximum(2.0 * self.columns[2], self._ref_rest.max(
            axis=1, initial=0.0))
        self._x_built = x.copy()
        self.rebuilds += 1
        self.max_halo = max(self.max_halo, h.num_ghosts)
        self.need_pairs = True

    def local(self, owned: npt.NDArray) -> npt.NDArray:
        """Owned rows followed by their halo copies; collective (no copy on one rank)."""
        if self.comm.size == 1:
            return owned
        return np.concatenate([owned, self.halo.exchange(owned)])

    def local_columns(self, columns: Sequence[npt.NDArray[np.float64]]
                      ) -> list[npt.NDArray[np.float64]]:
        """Each owned column, (n,) or (n, k), followed by its halo rows; collective.

        One exchange carries them all; each comes back contiguous. On one rank the columns
        are returned themselves (no halo, no copy).
        """
        if self.comm.size == 1:
            return list(columns)
        n = self.size_local
        flat = [c.reshape(n, -1) for c in columns]
        halo = self.halo.exchange_columns(flat)
        ng = halo.shape[0]
        out, k = [], 0
        for c, f in zip(columns, flat, strict=True):
            width = f.shape[1]
            local = np.empty((n + ng, width))
            local[:n] = f
            local[n:] = halo[:, k:k + width]
            out.append(local.reshape((n + ng, *c.shape[1:])))
            k += width
        return out

    def build_pairs(self, xl: npt.NDArray[np.float64]) -> None:
        """The pairs closer than their reach plus the skin at local positions ``xl``; local."""
        self.pi, self.pj, self.r0 = neighbour_pairs(
            xl, cutoff=self.kernel_reach + self.skin, num_owned=self.size_local,
            kind=self.kind, key=self.key, ref_keys=self._ref_keys, ref_rest=self._ref_rest,
            radius=np.minimum(self.reach_local + self.skin, self.kernel_reach + self.skin))
        self.need_pairs = False
