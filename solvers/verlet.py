"""Kick-drift-kick (velocity Verlet) as a PETSc TS of our own (``TSPYTHON``).

Hamilton's equations (eq 31) with the entropy variable X carried like the momentum:

    p += dt/2 F_n,  X += dt/2 R_n                      (opening kick, rates of the last step)
    c += dt p / m                                      (drift)
    F_{n+1}, R_{n+1} = rates(c, p + dt/2 F_n, X + dt/2 R_n)   (one evaluation, predicted p, X)
    p += dt/2 F_{n+1},  X += dt/2 R_{n+1}              (closing kick)

One right-hand side per step: the closing kick's rates open the next step. The viscosity
(eq 27) and the entropy rates need velocities and entropies at the new positions; they are
predicted by a further half kick with the old rates (as SPH codes do, Springel 2005), which
keeps the scheme second order. For a linear damping rate k that prediction makes the step
stable for k dt < 1 (the viscous rate bound of :mod:`hybrid_fx.step_bounds`): with the
momentum p and the evaluated momentum q, q' = p - k dt q and p' = (1 - k dt/2) p +
(k dt/2)(k dt - 1) q, whose eigenvalue reaches -1 at k dt = 1.

The rates are held here between steps (:attr:`KickDriftKick.rates`); the run's once-per-step
element update corrects their element forces (:meth:`ParticleModel.after_step`). A checkpoint
stores the state they were evaluated at (:attr:`KickDriftKick.evaluated`), and a restarted run
evaluates there again, so that it takes the unbroken run's steps.

After each kick a hook (the integrator's), given the kick's midpoint velocities, replaces the
kick's viscous heating, D dt/2 from the forces' own velocities, by the work the viscous
impulses really did at those velocities, which makes the viscous part of the energy balance exact
(:meth:`ParticleModel.exact_viscous_heating`).

Where the viscosity is not in the rates but a relaxation of its own (``relax``,
:meth:`ParticleModel.viscous_relaxation`), it is applied for dt/2 before the opening kick and
for dt/2 after the closing kick, outside the kick-drift-kick: the conservative kicks and the
drift then see the same velocities, as without viscosity, and the conservative part keeps its
second-order energy error (a relaxation between a kick and the drift would leave a
first-order one, the kick's work at velocities the drift did not move with). The
prediction repeats the opening relaxation as it repeats the opening kick.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from hybrid_fx import threads
from hybrid_fx.particles import state

#: Stability interval of the scheme on the negative real axis (lambda dt < 1).
RATE_INTERVAL = 1.0


class KickDriftKick:
    """PETSc TS python context of the kick-drift-kick step; collective through the RHS.

    Args:
        mass: Mass of each owned particle [g], one per block of the state.
        block: Entries per particle in the state (3 positions, 3 momenta, then others
            that are kicked like the momenta).
        after_kick: Called after each kick as ``after_kick(v_mid, y, duration)``: the
            kick's midpoint velocities (n, 3) [cm/us], the state it left (n, block), which
            the hook may change in place, and the kick's duration [us].
        relax: Called as ``relax(y, duration)`` before the opening kick and after the
            closing kick: changes the state (n, block) in place by a relaxation of that
            duration [us] and returns the change it made.
    """

    def __init__(self, mass: npt.NDArray[np.float64], *, block: int,
                 after_kick: Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64],
                                       float], None] | None = None,
                 relax: Callable[[npt.NDArray[np.float64], float], npt.NDArray[np.float64]]
                 | None = None):
        self.mass = np.ascontiguousarray(mass, dtype=np.float64)
        self.block = block
        self.after_kick = after_kick
        self.relax = relax
        #: Rates (n, block) at the current state, from the last step's evaluation, or None
        #: before the first (then the step evaluates them first).
        self.rates: npt.NDArray[np.float64] | None = None
        #: The state (n, block) those rates were evaluated at: the positions of the current
        #: state with the predicted momenta and entropies (what a checkpoint keeps).
        self.evaluated: npt.NDArray[np.float64] | None = None
        self._pred = None
        self._f = None
        self._v_mid: npt.NDArray[np.float64] | None = None  # the last kick's midpoint velocities

    def setUp(self, ts) -> None:  # noqa: N802  (PETSc's name)
        """Allocate the work vectors."""
        x = ts.getSolution()
        self._pred, self._f = x.duplicate(), x.duplicate()
        self._v_mid = np.empty((x.getLocalSize() // self.block, 3))

    def reset(self, ts) -> None:
        """Forget the rates (a new initial state)."""
        self.rates = self.evaluated = None

    def view(self, ts, viewer) -> None:
        """One line for ``-ts_view``."""
        viewer.printfASCII("  kick-drift-kick (velocity Verlet), one RHS per step\n")

    def _evaluate(self, ts, t: float, vec) -> npt.NDArray[np.float64]:
        assert self._f is not None
        ts.computeRHSFunction(t, vec, self._f)
        return self._f.getArray(readonly=True).reshape(-1, self.block)

    def step(self, ts) -> None:
        """Advance the solution by the TS's time step; collective."""
        t, dt = ts.getTime(), ts.getTimeStep()
        x = ts.getSolution()
        if self.rates is None:
            self.rates = self._evaluate(ts, t, x).copy()
            self.evaluated = x.getArray(readonly=True).reshape(-1, self.block).copy()
        r = self.rates
        y = x.getArray().reshape(-1, self.block)
        half = 0.5 * dt
        change = self.relax(y, half) if self.relax is not None else None
        self._kick(y, r, half)
        assert self._pred is not None
        pred = self._pred.getArray().reshape(-1, self.block)
        state.drift_and_predict(y, r, dt, half, self.mass, pred)
        if change is not None:
            pred[:, 3:] += change[:, 3:]
        r[:] = self._evaluate(ts, t + dt, self._pred)
        self.evaluated = threads.copy(pred)
        self._kick(y, r, half)
        if self.relax is not None:
            self.relax(y, half)
        ts.setTime(t + dt)

    def _kick(self, y: npt.NDArray[np.float64], r: npt.NDArray[np.float64],
              duration: float) -> None:
        """P += duration F, X += duration dX/dt, then the after-kick hook; in place."""
        assert self._v_mid is not None
        state.kick(y, r, duration, self.mass, self._v_mid)
        if self.after_kick is not None:
            self.after_kick(self._v_mid, y, duration)
