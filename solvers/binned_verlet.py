"""Kick-drift-kick with power-of-two step bins per particle (issue 11 item 4).

The terms of Hamilton's equations are kicked each at its own period, the multiple time
stepping (impulse, r-RESPA) form of kick-drift-kick described in docs/step_bins.md:

* particle i's pressure and stencil terms step with i's bin k_i, a pair's viscosity and
  conduction and an element's shear and tension with the finest bin of their particles;
* bin k steps 2^k times the cycle's finest step delta; every particle drifts every finest
  step;
* a term in bin k is kicked at the boundaries of its period only, with its force there
  times half its period, as the global scheme kicks every term every step. Each term
  pushes its particles with forces that sum to zero, so momentum is exact whatever the
  bins; with every particle in bin 0 it is the global kick-drift-kick bit for bit.

A cycle is 2^K finest steps (K the largest bin in use). The bins are chosen at the start of
each cycle (a sync point, where every bin's period ends) from each particle's own step
bounds (the skin travel bound per particle among them), rising by at most one bin per
:data:`LIMITER_HOPS` neighbour hops within the kernel reach, and the cycle is
shortened to land on output times. Within a cycle a particle may only go to a finer bin, at
a boundary of its own, when the bounds evaluated there ask for it (with its neighbours at a
boundary kept within the limiter's reach of it): the plan leaves :data:`HEADROOM` bins below the
finest step the bounds ask for at the sync point, and the steps taken are those of the
finest bin in use. Only at sync points is the state complete (every kick closed): output,
energy checks and checkpoints happen there, and the integrator steps a whole cycle at once.

What a step needs of the terms of each bin is kept apart, ``rows[k]`` (n, 7): the forces
and entropy rates of bin k's terms at their last evaluation. A kick applies the sum of the
rows of the bins at a boundary, row k weighted by 2^k; the prediction of the velocities
(and entropies) an evaluation sees adds the closing half kicks about to happen, i.e. the
rows of the bins whose periods end there (as the global scheme adds its last rates).
Density and EOS are evaluated for every particle at every finest step in this first form;
the terms of the bins not at a boundary are skipped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.binned_rates import BinnedRates
from hybrid_fx.model import BoundInputs
from hybrid_fx.particles import state
from hybrid_fx.step_bins import assign_bins, limit_sweep
from hybrid_fx.step_bounds import StepBounds, StepPolicy

#: Bins left below the finest step a cycle's plan asks for, for particles whose bounds
#: shrink within the cycle (a factor 2^HEADROOM). Two took 1.6x the steps of one on the
#: shot for a hardly smaller error (docs/step_bins.md).
HEADROOM = 1
#: A particle at a boundary goes to a finer bin when its own step has fallen below this
#: fraction of its bin's step [-] (1: whenever the bounds ask). 0.7 keeps a particle
#: within its stability limits (Courant 0.4 / 0.7, viscous 0.6 / 0.7 of the interval) and
#: spares the halvings of small dips.
REFINE_BELOW = 0.7
#: Neighbour hops per bin of the limiter [-] (1: neighbours at most one bin apart, as
#: Saitoh & Makino's strictest). On the shot one hop gave 10x the energy error of four.
LIMITER_HOPS = 4


def boundary_top(position: int, largest: int) -> int:
    """The largest bin whose period ends at finest step ``position`` of a cycle [-].

    Bin k's periods end where the position is a multiple of 2^k; position 0 (and the
    cycle's end, 2^largest) closes every bin up to ``largest``.
    """
    if position % (1 << largest) == 0:
        return largest
    return (position & -position).bit_length() - 1


def weighted_sum(rows: npt.NDArray[np.float64], top: int,
                 occupied: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64]:
    """Sum over the occupied bins k <= top of 2^k rows[k] (n, 7): a kick's rates per finest step.

    The weights are powers of two, so with one bin in use this is that bin's rows times
    2^k exactly (the global scheme's rates when the steps are the same).
    """
    used = [k for k in range(top + 1) if occupied[k]]
    if not used:
        return np.zeros(rows.shape[1:])
    out = np.ldexp(1.0, used[0]) * rows[used[0]]
    for k in used[1:]:
        out += np.ldexp(1.0, k) * rows[k]
    return out


def occupancy(comm: MPI.Comm, level: npt.NDArray[np.int64], largest: int
              ) -> npt.NDArray[np.bool_]:
    """Which bins 0..largest hold a particle on some rank; collective."""
    mine = (np.bincount(level, minlength=largest + 1)[: largest + 1] > 0).astype(np.int64)
    out = np.empty_like(mine)
    comm.Allreduce(mine, out, op=MPI.MAX)  # (the pickle-based allreduce cannot MAX arrays)
    return out.astype(bool)


@dataclass
class CyclePlan:
    """One cycle: its finest step [us], its largest bin, what set the step it asks for."""

    finest: float
    largest: int
    bound: str

    @property
    def positions(self) -> int:
        """The cycle's length in finest steps."""
        return 1 << self.largest


class BinnedKickDriftKick:
    """PETSc TS python context of one step of a binned cycle; collective.

    The step is the period of the finest bin in use (:attr:`stride` finest steps); the
    kicks weight bin k by 2^k per finest step (:attr:`finest`).

    Args:
        terms: The right-hand side by bin.
        after_kick: As :class:`hybrid_fx.solvers.verlet.KickDriftKick`'s: makes a kick's
            viscous heating exact, given its midpoint velocities.
    """

    def __init__(self, terms: BinnedRates, *,
                 after_kick: Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64],
                                       float], None]):
        self.terms = terms
        self.mass = np.ascontiguousarray(terms.model.particles.mass)
        self.after_kick = after_kick
        #: rows[k]: bin k's rates at its last evaluation (bins + 1, n, 7).
        self.rows: npt.NDArray[np.float64] | None = None
        #: The state the last evaluation was at (what a checkpoint keeps).
        self.evaluated: npt.NDArray[np.float64] | None = None
        self.position = 0  # finest steps into the cycle
        self.stride = 1  # finest steps per step: the finest bin in use
        self.largest = 0
        self.finest = 0.0  # the cycle's finest step [us]
        self.occupied = np.ones(1, dtype=bool)
        self._pred = None
        self._v_mid: npt.NDArray[np.float64] | None = None

    def setUp(self, ts) -> None:  # noqa: N802  (PETSc's name)
        """Allocate the work vectors."""
        x = ts.getSolution()
        self._pred = x.duplicate()
        self._v_mid = np.empty((x.getLocalSize() // 7, 3))

    def reset(self, ts) -> None:
        """Forget the rows (a new initial state)."""
        self.rows = self.evaluated = None

    def view(self, ts, viewer) -> None:
        """One line for ``-ts_view``."""
        viewer.printfASCII("  kick-drift-kick with power-of-two step bins per particle\n")

    def step(self, ts) -> None:
        """Advance by one step (the finest bin's period); collective."""
        assert self.rows is not None and self._pred is not None
        t, dt = ts.getTime(), ts.getTimeStep()
        y = ts.getSolution().getArray().reshape(-1, 7)
        half = 0.5 * self.finest
        occ = self.occupied
        self._kick(y, weighted_sum(self.rows, boundary_top(self.position, self.largest), occ),
                   half)
        closing = boundary_top(self.position + self.stride, self.largest)
        pred = self._pred.getArray().reshape(-1, 7)
        state.drift_and_predict(y, weighted_sum(self.rows, closing, occ), dt, half,
                                   self.mass, pred)
        self.rows[: closing + 1] = self.terms.rates_by_level(t + dt, pred, closing, occ)
        self.evaluated = pred.copy()
        self._kick(y, weighted_sum(self.rows, closing, occ), half)
        self.position += self.stride
        ts.setTime(t + dt)

    def _kick(self, y: npt.NDArray[np.float64], r: npt.NDArray[np.float64],
              duration: float) -> None:
        assert self._v_mid is not None
        state.kick(y, r, duration, self.mass, self._v_mid)
        self.after_kick(self._v_mid, y, duration)


class BinnedCycle:
    """Plans and bins of the binned kick-drift-kick cycles of an :class:`Integrator`.

    Args:
        comm: The model's communicator.
        terms: The right-hand side by bin.
        policy: How bounds become steps (the global scheme's).
        max_level: The largest bin above the finest step a plan asks for [-] (>= 1).
    """

    def __init__(self, comm: MPI.Comm, terms: BinnedRates, policy: StepPolicy, *,
                 max_level: int):
        if max_level < 1:
            raise ValueError(f"max_level must be >= 1, given {max_level}")
        self.comm = comm
        self.terms = terms
        self.model = terms.model
        self.policy = policy
        self.max_level = max_level
        #: The bound inputs of the last sync evaluation, from which the next cycle's bins
        #: are chosen (None: evaluate first).
        self.sync_inputs: BoundInputs | None = None
        self.cycles = 0
        #: Particle updates (this rank's particles at a boundary, summed over steps).
        self.updates = 0
        #: Owned particles sent to a finer bin within a cycle, summed over the steps.
        self.refined = 0
        #: Owned particle-steps whose own bound, at a boundary, was shorter than the
        #: finest step the cycle allows (the headroom spent).
        self.headroom_spent = 0
        #: Steps at which some particle was sent to a finer bin (a second force pass).
        self.regroups = 0
        self.largest_used = 0
        #: The step count this leg of the run started at (a restart's).
        self.first_step = 0

    def start(self, t: float, y: npt.NDArray[np.float64]) -> None:
        """Evaluate at a sync state (a run's start, a restart) for the first plan; collective."""
        self.terms.level = np.zeros(self.model.size_local, dtype=np.int64)
        self.terms.rates_by_level(t, y, 0)
        self.keep_sync_inputs()

    def keep_sync_inputs(self) -> None:
        """Keep the last evaluation's bound inputs for the next plan (a frame may evaluate)."""
        self.sync_inputs = self.model.step_bounds.inputs.copy()

    def plan(self, bounds: StepBounds, max_dt: float, max_steps: int | None
             ) -> tuple[CyclePlan, npt.NDArray[np.int64]]:
        """The next cycle and the owned particles' bins; collective.

        The step the bounds ask for is the global scheme's (shortened to ``max_dt``), and
        the cycle's finest step is :data:`HEADROOM` bins below it. Each particle's bin is
        the largest power of two of the finest step within its own step, rising by at most
        one bin per :data:`LIMITER_HOPS` hops between neighbours within the kernel reach,
        and limited to a cycle within ``max_dt`` and ``max_steps`` steps of the asked-for
        length.
        """
        step, bound = self.policy.step(bounds)
        if not np.isfinite(step) or step <= 0.0:
            raise ValueError(f"no finite stable time step ({bounds})")
        if max_dt < step:
            step, bound = max_dt, "landing"
        assert self.sync_inputs is not None
        own = self.model.step_bounds.own_steps(self.policy, self.sync_inputs)
        k = HEADROOM + assign_bins(np.maximum(own, step), step, max_level=self.max_level)
        k = self._limited(k, np.ones(k.size, dtype=bool))
        above = int(self.comm.allreduce(int(k.max(initial=HEADROOM)), op=MPI.MAX)) - HEADROOM
        while above > 0 and ((1 << above) * step > max_dt * (1 + 1e-12)
                             or (max_steps is not None and (1 << above) > max_steps)):
            above -= 1
        largest = HEADROOM + above
        return CyclePlan(np.ldexp(step, -HEADROOM), largest, bound), np.minimum(k, largest)

    def refine(self, level: npt.NDArray[np.int64], active: npt.NDArray[np.bool_],
               finest: float) -> npt.NDArray[np.int64] | None:
        """Finer bins for the particles at a boundary whose bounds ask for them; collective.

        From the last evaluation's bounds (every pair and element of a particle at a
        boundary was in it). Returns the new bins, or None where none changed on any rank.
        """
        own = self.model.step_bounds.own_steps(self.policy, self.model.step_bounds.inputs)
        ask = level.copy()
        short = active & (own < REFINE_BELOW * np.ldexp(finest, level) * (1 - 1e-12))
        if self.comm.allreduce(int(short.any()), op=MPI.MAX) == 0:
            return None
        with np.errstate(divide="ignore"):
            fits = np.floor(np.log2(np.maximum(own[short], 0.0) / finest)).astype(np.int64)
        self.headroom_spent += int(np.count_nonzero(fits < 0))
        ask[short] = np.clip(fits, 0, level[short])
        new = self._limited(ask, active)
        changed = int(np.count_nonzero(new != level))
        self.refined += changed
        if self.comm.allreduce(changed, op=MPI.SUM) == 0:
            return None
        self.regroups += 1
        return new

    def _limited(self, k: npt.NDArray[np.int64], free: npt.NDArray[np.bool_]
                 ) -> npt.NDArray[np.int64]:
        """Bins rising one per LIMITER_HOPS hops within the kernel reach; only ``free`` move."""
        nb = self.model.nbr
        xl = self.terms.last_positions_local
        d = xl[nb.pi] - xl[nb.pj]
        near = np.einsum("ij,ij->i", d, d) < nb.kernel_reach**2
        pi, pj = nb.pi[near], nb.pj[near]
        hops = LIMITER_HOPS
        k = k * hops  # (on a scale of 1/hops bin: one bin per `hops` neighbour hops)
        for _ in range(int(self.comm.allreduce(int(k.max(initial=0)), op=MPI.MAX)) + 2):
            (as_float,) = nb.local_columns((k.astype(np.float64),))
            new = limit_sweep(pi, pj, as_float.astype(np.int64), k, free)
            done = np.array_equal(new, k)
            k = new
            if self.comm.allreduce(int(done), op=MPI.MIN):
                break
        return k // hops
