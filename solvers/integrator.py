"""Explicit time integration with PETSc TS, the step recomputed every step from the CFL bound.

The Runge-Kutta scheme is PETSc's (``TSRK``; ``-hfx_ts_rk_type`` or the scene's
``numerics.scheme`` choose it). PETSc's error-based step adaptivity is switched off
(``-hfx_ts_adapt_type none``): the step is the stability bound of the last step's stages times
the Courant number, set before each step.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.model import BLOCK, NumericalBlowUp, ParticleModel

PREFIX = "hfx_"


class Integrator:
    """Advance a :class:`ParticleModel` with PETSc TS; collective on ``comm``.

    Args:
        comm: The model's communicator.
        model: The right-hand side.
        y0: Initial blocked state (n, 7).
        scheme: PETSc TS RK type ("2a", "3bs", "4", ...).
        cfl: Courant number applied to the model's stable step.
        petsc_options: Extra PETSc options (without the prefix), applied before setFromOptions.
    """

    def __init__(self, comm: MPI.Comm, model: ParticleModel, y0: npt.NDArray[np.float64], *,
                 scheme: str, cfl: float, petsc_options: dict[str, str] | None = None):
        from dolfinx.la.petsc import create_vector
        from petsc4py import PETSc

        self.comm = comm
        self.model = model
        self.cfl = cfl
        self._error: BaseException | None = None
        self.x = create_vector([(model.particles.index_map, BLOCK)])
        self.x.getArray()[:] = y0.ravel()
        opts = PETSc.Options()
        opts[f"{PREFIX}ts_adapt_type"] = "none"  # type: ignore[index]
        for k, v in (petsc_options or {}).items():
            opts[f"{PREFIX}{k}"] = v  # type: ignore[index]
        ts = PETSc.TS().create(comm)  # type: ignore[arg-type]
        ts.setOptionsPrefix(PREFIX)
        ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)  # type: ignore[arg-type]
        ts.setType(PETSc.TS.Type.RK)
        ts.setRKType(scheme)
        ts.setRHSFunction(self._rhs, self.x.duplicate())
        ts.setMaxTime(1e300)
        ts.setMaxSteps(2**31 - 1)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)  # type: ignore[arg-type]
        ts.setTime(0.0)
        ts.setTimeStep(1.0)
        ts.setFromOptions()
        # The options database is process-global: leave nothing behind for the next TS.
        for k in ["ts_adapt_type", *(petsc_options or {})]:
            opts.delValue(f"{PREFIX}{k}")
        ts.setSolution(self.x)
        ts.setUp()
        self.ts = ts
        self.scheme = ts.getRKType()

    def _rhs(self, ts, t: float, x, f) -> None:
        try:
            y = x.getArray(readonly=True).reshape(-1, BLOCK)
            self.model.rates(t, y, out=f.getArray().reshape(-1, BLOCK))
        except BaseException as err:  # keep the real error; PETSc only reports a code
            self._error = err
            raise

    @property
    def time(self) -> float:
        """Current simulated time [us]."""
        return float(self.ts.getTime())

    @property
    def steps(self) -> int:
        """Steps taken."""
        return int(self.ts.getStepNumber())

    def state(self) -> npt.NDArray[np.float64]:
        """Current blocked state (n, 7), a copy."""
        return np.array(self.x.getArray(readonly=True), dtype=np.float64).reshape(-1, BLOCK)

    def evaluate(self) -> npt.NDArray[np.float64]:
        """Evaluate the model at the current state (refreshes its fields); collective.

        The step bounds that evaluation finds are discarded: a step depends only on the
        evaluations of the steps themselves, not on when output or checks looked at the
        state (so a run restarted from a frame takes the steps the unbroken run took).
        """
        m = self.model
        pending = (m.dt_stable, m.dt_travel)
        rates = m.rates(self.time, self.state())
        m.dt_stable, m.dt_travel = pending
        return rates

    def restore(self, y: npt.NDArray[np.float64], *, time: float, steps: int) -> None:
        """Set the state (n, 7), the time [us] and the step count, as a checkpoint holds."""
        self.x.getArray()[:] = np.asarray(y, dtype=np.float64).ravel()
        self.ts.setTime(time)
        self.ts.setStepNumber(steps)

    def step(self, *, max_dt: float = np.inf) -> float:
        """Take one step (at most ``max_dt``); returns the step; collective.

        The step is the CFL factor times the model's stable step, or the skin travel step
        (no particle moves more than half the neighbour skin) if that is smaller.

        Raises:
            NumericalBlowUp: With the model's diagnosis if the state went non-finite.
        """
        from petsc4py import PETSc

        stable, travel = self.model.take_step_bounds()
        dt = min(self.cfl * stable, travel)
        if not np.isfinite(dt) or dt <= 0.0:  # no evaluation yet: one that counts
            self.model.rates(self.time, self.state())
            stable, travel = self.model.take_step_bounds()
            dt = min(self.cfl * stable, travel)
        if not np.isfinite(dt) or dt <= 0.0:
            raise NumericalBlowUp(f"no finite stable time step at t = {self.time:.6g} us")
        dt = min(dt, max_dt)
        self.ts.setTimeStep(dt)
        try:
            self.ts.step()
        except PETSc.Error:
            err, self._error = self._error, None
            if err is not None:
                raise err from None
            raise
        updated = self.model.after_step(self.state(), dt, self.time)
        if updated is not None:
            self.x.getArray()[:] = updated.ravel()
        return dt

    def run_until(self, t_end: float, *, on_step: Callable[[float], None] | None = None
                  ) -> None:
        """Step until ``t_end`` [us], the last step shortened to land on it; collective."""
        while self.time < t_end * (1.0 - 1e-12):
            dt = self.step(max_dt=t_end - self.time)
            if on_step is not None:
                on_step(dt)
