"""Explicit time integration with PETSc TS, the step recomputed every step from its bounds.

Two families (the scene's ``numerics.scheme``, or ``--petsc "-ts_type ..."``):

* ``"kdk"``: kick-drift-kick (velocity Verlet), one right-hand side per step, a PETSc TS of
  our own (``TSPYTHON``, :mod:`hybrid_fx.solvers.verlet`);
* a PETSc Runge-Kutta type (``TSRK``: "2a", "3bs", "4", ...; ``-hfx_ts_rk_type``).

PETSc's error-based step adaptivity is switched off (``-hfx_ts_adapt_type none``): the step
is the smallest of the Courant number times the wave bound, the viscous safety factor times
the scheme's real-axis stability interval times the viscous rate bound, and the skin travel
bound, all from the last step's evaluations (:mod:`hybrid_fx.step_bounds`). PETSc monitors
(``-hfx_ts_monitor``) are called after every step.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx import threads
from hybrid_fx.binned_rates import BinnedRates
from hybrid_fx.model import BLOCK, NumericalBlowUp, ParticleModel
from hybrid_fx.solvers import binned_verlet, verlet
from hybrid_fx.step_bounds import StepBounds, StepPolicy

PREFIX = "hfx_"

#: Stability intervals on the negative real axis of the Runge-Kutta types whose stability
#: polynomial is fixed by their order (s stages, order s: sum_k z^k / k!, k <= s).
RK_RATE_INTERVALS = {"1fe": 2.0, "2a": 2.0, "3": 2.5127, "3bs": 2.5127, "4": 2.7853}
#: Any other explicit RK type of order >= 2 is stable at least to 2 on the real axis.
RK_RATE_INTERVAL_DEFAULT = 2.0


class Integrator:
    """Advance a :class:`ParticleModel` with PETSc TS; collective on ``comm``.

    Args:
        comm: The model's communicator.
        model: The right-hand side.
        y0: Initial blocked state (n, 7).
        scheme: "kdk" or a PETSc TS RK type ("2a", "3bs", "4", ...).
        cfl: Courant number applied to the wave bound [-].
        viscous_safety: Fraction of the scheme's viscous stability limit used [-].
        petsc_options: Extra PETSc options (without the prefix), applied before setFromOptions.
        step_bins: The largest step bin [-] (0: one global step). With bins each
            :meth:`step` is a whole cycle of finest steps (:mod:`.binned_verlet`).
    """

    def __init__(self, comm: MPI.Comm, model: ParticleModel, y0: npt.NDArray[np.float64], *,
                 scheme: str, cfl: float, viscous_safety: float,
                 petsc_options: dict[str, str] | None = None, step_bins: int = 0):
        from dolfinx.la.petsc import create_vector
        from petsc4py import PETSc

        self.comm = comm
        self.model = model
        self.cfl = cfl
        self.viscous_safety = viscous_safety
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
        kick_viscosity = model.viscosity_update == "kick"
        self._kdk = verlet.KickDriftKick(
            model.particles.mass, block=BLOCK,
            after_kick=None if kick_viscosity else self._exact_heating,
            relax=self._viscous_relaxation if kick_viscosity else None)
        self._binned: binned_verlet.BinnedKickDriftKick | None = None
        #: The model's terms by step bin, or None (one global step).
        self.terms: BinnedRates | None = None
        if step_bins > 0:
            if scheme != "kdk" or kick_viscosity:
                raise ValueError("step bins need numerics.scheme = 'kdk' and "
                                 "numerics.viscosity_update = 'rates'")
            self.terms = BinnedRates(model)
            self._binned = binned_verlet.BinnedKickDriftKick(self.terms,
                                                             after_kick=self._exact_heating)
        if scheme == "kdk":
            ts.setType(PETSc.TS.Type.PYTHON)
            ts.setPythonContext(self._binned if self._binned is not None else self._kdk)
        else:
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
        if ts.getType() == PETSc.TS.Type.PYTHON and ts.getPythonContext() is None:
            ts.setPythonContext(self._kdk)  # -ts_type python named on the command line
        if self._binned is not None and ts.getPythonContext() is not self._binned:
            raise ValueError("--petsc: step bins need their own kick-drift-kick TS "
                             "(numerics.step_bins = 0 for another TS type)")
        ts.setSolution(self.x)
        ts.setUp()
        self.ts = ts
        if ts.getType() == PETSc.TS.Type.PYTHON:
            self.scheme = "kdk"
            interval = verlet.RATE_INTERVAL
        elif ts.getType() == PETSc.TS.Type.RK:
            self.scheme = ts.getRKType()
            interval = RK_RATE_INTERVALS.get(self.scheme, RK_RATE_INTERVAL_DEFAULT)
        else:
            raise ValueError(f"--petsc: the TS type must be rk or python (kick-drift-kick), "
                             f"given {ts.getType()!r}")
        if kick_viscosity:
            if self.scheme != "kdk":
                raise ValueError(f"--petsc: numerics.viscosity_update = 'kick' needs the "
                                 f"kick-drift-kick TS (python), given {self.scheme!r}")
            interval = np.inf  # the relaxation has no viscous step bound
        self.policy = StepPolicy(cfl=cfl, rate_interval=interval,
                                 viscous_safety=viscous_safety)
        #: The step bins' cycles, or None (one global step).
        self.bins = (binned_verlet.BinnedCycle(comm, self.terms, self.policy,
                                               max_level=step_bins)
                     if self._binned is not None else None)
        #: How many steps each bound set ("wave", "rate", "travel", or "landing" for a step
        #: shortened to land on an output time).
        self.bound_counts: Counter[str] = Counter()

    def _exact_heating(self, v_mid: npt.NDArray[np.float64], y: npt.NDArray[np.float64],
                       duration: float) -> None:
        """Make a kick's viscous heating exact (v_mid: its midpoint velocities); collective."""
        y[:, 6] += self.model.exact_viscous_heating(v_mid, duration)

    def _viscous_relaxation(self, y: npt.NDArray[np.float64], duration: float
                            ) -> npt.NDArray[np.float64]:
        """Relax y's viscous pairs for ``duration`` in place, returning the change; collective."""
        change = np.zeros_like(y)
        change[:, 3:6], change[:, 6] = self.model.viscous_relaxation(y, duration)
        y[:, 3:] += change[:, 3:]
        return change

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

    @property
    def kept_rates(self) -> npt.NDArray[np.float64] | None:
        """The rates a kick-drift-kick step opens with (n, 7), or None (RK, or not yet)."""
        return self._kdk.rates if self.scheme == "kdk" and self._binned is None else None

    @property
    def evaluated_state(self) -> npt.NDArray[np.float64] | None:
        """The state (n, 7) the kept kick-drift-kick rates were evaluated at, or None."""
        if self._binned is not None:
            return self._binned.evaluated
        return self._kdk.evaluated if self.scheme == "kdk" else None

    def state(self) -> npt.NDArray[np.float64]:
        """Current blocked state (n, 7), a copy."""
        return threads.copy(self.x.getArray(readonly=True).reshape(-1, BLOCK))

    def evaluate(self) -> npt.NDArray[np.float64]:
        """Evaluate the model at the current state (refreshes its fields); collective.

        The step bounds that evaluation finds are discarded: a step depends only on the
        evaluations of the steps themselves, not on when output or checks looked at the
        state (so a run restarted from a frame takes the steps the unbroken run took).
        """
        m = self.model
        viscous = m.viscous
        with m.step_bounds.set_aside():
            rates = m.rates(self.time, self.state())
        m.viscous = viscous
        return rates

    def restore(self, y: npt.NDArray[np.float64], *, time: float, steps: int,
                evaluated: npt.NDArray[np.float64] | None = None) -> None:
        """Set the state (n, 7), the time [us] and the step count, as a checkpoint holds.

        ``evaluated`` is the state a kick-drift-kick run's last evaluation was at
        (:attr:`evaluated_state`; ignored by RK schemes): it is evaluated again, collectively,
        for the rates and the viscous record the next step opens with. The step bounds that
        evaluation finds are discarded (the checkpoint has the pending ones).
        """
        self.x.getArray()[:] = np.asarray(y, dtype=np.float64).ravel()
        self.ts.setTime(time)
        self.ts.setStepNumber(steps)
        self._kdk.rates = self._kdk.evaluated = None
        if self._binned is not None:
            assert self.bins is not None
            # A checkpoint is at a sync point: the bins are planned again from there.
            self._binned.rows = None
            self.bins.first_step = steps
            if evaluated is not None:
                state = np.array(evaluated, dtype=np.float64)
                with self.model.step_bounds.set_aside():
                    self.bins.start(time, state)
                self._binned.evaluated = state
            return
        if self.scheme == "kdk" and evaluated is not None:
            state = np.array(evaluated, dtype=np.float64)
            with self.model.step_bounds.set_aside():
                self._kdk.rates = self.model.rates(time, state)
            self._kdk.evaluated = state

    def _bounds(self) -> StepBounds:
        b = self.model.step_bounds.take(self.model.comm)
        if not b.finite:  # no evaluation yet: one that counts (and opens a kdk step)
            y = self.state()
            rates = self.model.rates(self.time, y)
            if self.scheme == "kdk":
                self._kdk.rates, self._kdk.evaluated = rates, y
            b = self.model.step_bounds.take(self.model.comm)
        return b

    def step(self, *, max_dt: float = np.inf, max_steps: int | None = None) -> float:
        """Take one step (at most ``max_dt``); returns the step; collective.

        With step bins the step is a whole cycle of finest steps (at most ``max_steps`` of
        them), from one sync point to the next; :attr:`steps` counts the finest steps.

        Raises:
            NumericalBlowUp: With the model's diagnosis if the state went non-finite.
        """
        if self.bins is not None:
            return self._cycle(max_dt, max_steps)
        dt, bound = self.policy.step(self._bounds())
        if not np.isfinite(dt) or dt <= 0.0:
            raise NumericalBlowUp(f"no finite stable time step at t = {self.time:.6g} us")
        if max_dt < dt:
            dt, bound = max_dt, "landing"
        self.bound_counts[bound] += 1
        self.ts.setTimeStep(dt)
        self._ts_step()
        updated = self.model.after_step(self.state(), dt, self.time, rates=self.kept_rates)
        if updated is not None:
            self.x.getArray()[:] = updated.ravel()
        self.ts.monitor(self.steps, self.time, self.x)
        return dt

    def _cycle(self, max_dt: float, max_steps: int | None) -> float:
        """One cycle of binned steps (:mod:`.binned_verlet`); its length [us]; collective."""
        bins, ctx, model = self.bins, self._binned, self.model
        assert bins is not None and ctx is not None
        if ctx.rows is None and bins.sync_inputs is None:  # a run's start: one evaluation
            bins.start(self.time, self.state())
            ctx.evaluated = self.state()
        try:
            plan, level = bins.plan(model.step_bounds.take(model.comm), max_dt, max_steps)
        except ValueError as err:
            raise NumericalBlowUp(f"{err} at t = {self.time:.6g} us") from None
        terms = self.terms
        assert terms is not None
        same = (ctx.rows is not None and ctx.rows.shape[0] == plan.largest + 1
                and np.array_equal(level, terms.level))
        ctx.position, ctx.largest, ctx.finest = 0, plan.largest, plan.finest
        if not self.comm.allreduce(int(same), op=MPI.MIN):
            # New bins: the sync evaluation's terms regrouped for the cycle's first kick.
            self._set_levels(level, plan.largest)
            ctx.rows = terms.regrouped_rates(plan.largest, ctx.occupied)
        bins.cycles += 1
        start = self.time
        while ctx.position < plan.positions:
            level = terms.level
            self.bound_counts[plan.bound] += 1
            self.ts.setTimeStep(ctx.stride * plan.finest)
            self._ts_step()
            top = binned_verlet.boundary_top(ctx.position, plan.largest)
            active = level <= top
            bins.updates += int(np.count_nonzero(active))
            updated = terms.after_step(self.state(), top, plan.finest, self.time, ctx.rows,
                                       ctx.occupied, step_level=binned_verlet.HEADROOM)
            if updated is not None:
                self.x.getArray()[:] = updated.ravel()
            if ctx.position < plan.positions:
                # The plan reads the sync evaluation's bounds alone.
                model.step_bounds.pending = StepBounds()
                finer = bins.refine(level, active, plan.finest)
                if finer is not None:
                    self._set_levels(finer, plan.largest)
                    ctx.rows[: top + 1] = terms.regrouped_rates(top, ctx.occupied)
            self.ts.monitor(self.steps, self.time, self.x)
        bins.keep_sync_inputs()
        return self.time - start

    def _set_levels(self, level: npt.NDArray[np.int64], largest: int) -> None:
        """Put the particles (and elements) in these bins; collective."""
        ctx, model, bins = self._binned, self.model, self.bins
        assert ctx is not None and bins is not None and self.terms is not None
        self.terms.level = level
        if model.elements is not None:
            model.elements.set_levels(level)
        ctx.occupied = binned_verlet.occupancy(self.comm, level, largest)
        finest = int(np.argmax(ctx.occupied))
        ctx.stride = 1 << finest
        bins.largest_used = max(bins.largest_used, largest - finest)

    def _ts_step(self) -> None:
        """One TS step, the model's own error raised rather than PETSc's code."""
        from petsc4py import PETSc

        try:
            self.ts.step()
        except PETSc.Error:
            err, self._error = self._error, None
            if err is not None:
                raise err from None
            raise

    def run_until(self, t_end: float, *, on_step: Callable[[float], None] | None = None
                  ) -> None:
        """Step until ``t_end`` [us], the last step shortened to land on it; collective."""
        while self.time < t_end * (1.0 - 1e-12):
            dt = self.step(max_dt=t_end - self.time)
            if on_step is not None:
                on_step(dt)
