"""What each evaluation says about the step: per-particle bounds and the global ones; local.

An evaluation's pair pass yields, per owned particle, the fastest closing speed of a pair
within reach, the viscous rate and whether any force-carrying term touches it
(:class:`BoundInputs`). :class:`ParticleStepBounds` turns them into each particle's wave and
viscous-rate bounds (:func:`hybrid_fx.particles.kernels.particle_step_bounds`, with the
elements' shear wave), tightens the global :class:`hybrid_fx.step_bounds.StepBounds` until
the integrator takes them, and gives the per-particle steps that step bins plan with.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.particles import kernels
from hybrid_fx.step_bounds import StepBounds, StepPolicy

if TYPE_CHECKING:
    from hybrid_fx.elements.terms import ElementTerms


class BoundInputs(NamedTuple):
    """What an evaluation's per-particle step bounds are made of (owned rows)."""

    closing: npt.NDArray[np.float64]
    damping: npt.NDArray[np.float64]
    touching: npt.NDArray[np.float64]
    rho: npt.NDArray[np.float64]
    c: npt.NDArray[np.float64]
    velocity: npt.NDArray[np.float64]

    def copy(self) -> BoundInputs:
        """The same, every array copied (kept past the next evaluation)."""
        return BoundInputs(*(a.copy() for a in self))


class ParticleStepBounds:
    """The step bounds of a rank's owned particles, per particle and global.

    Args:
        h: Each owned particle's kernel radius [cm] (n,).
        rho0: Each owned particle's reference density [g/cm3] (n,).
        skin: The neighbour lists' Verlet skin [cm].
        elements: The element terms whose shear wave adds to the sound speed (None: none).
    """

    def __init__(self, h: npt.NDArray[np.float64], rho0: npt.NDArray[np.float64], *,
                 skin: float, elements: ElementTerms | None = None):
        self.h = h
        self.rho0 = rho0
        self.skin = skin
        self.elements = elements
        #: Bounds found by the evaluations since the last :meth:`take`. The skin travel
        #: bound keeps a body in free flight from jumping from outside the neighbour lists
        #: deep into contact within one step (the CFL bound knows only cold sound speeds
        #: until contact; at 70 km/s that step put 3.7% of the energy in,
        #: docs/stability.md).
        self.pending = StepBounds()
        #: Each owned particle's wave and viscous-rate bounds [us] at the last evaluation.
        self.wave = np.full(h.shape[0], np.inf)
        self.rate = np.full(h.shape[0], np.inf)
        self._inputs: BoundInputs | None = None
        self._shear_c2 = np.zeros(h.shape[0])
        self._shear_version = -1  # the element state version _shear_c2 was computed at

    @property
    def inputs(self) -> BoundInputs:
        """What the last evaluation's per-particle bounds were made of."""
        assert self._inputs is not None, "no evaluation yet"
        return self._inputs

    def record(self, inputs: BoundInputs, *, travel: float) -> None:
        """One evaluation's bounds; ``travel`` its skin travel bound [us] (global).

        The travel bound is the neighbourhood's (:meth:`Neighbourhood.travel_bound`): it
        needs the relative motion of nearby particles on every rank.
        """
        self._inputs = inputs
        self.particle_bounds(inputs, self.wave, self.rate)
        self.pending.tighten(wave=float(self.wave.min(initial=np.inf)),
                             rate=float(self.rate.min(initial=np.inf)), travel=travel)

    def particle_bounds(self, inputs: BoundInputs, wave: npt.NDArray[np.float64],
                        rate: npt.NDArray[np.float64]) -> None:
        """Each owned particle's wave and rate bounds [us] from ``inputs``, into the arrays."""
        closing, damping, touching, rho, c, _ = inputs
        # Elements add the shear wave speed: c^2 + 4/3 mu / rho0.
        # A particle with no force-carrying pair and no intact element is free: its sound
        # speed bounds nothing (hot free debris set the shot's step, docs/stability.md).
        if self.elements is not None:
            if self._shear_version != self.elements.state_version:  # the same on all ranks
                # Failed and damaged elements carry less shear wave: the bound follows them.
                self._shear_c2 = self.elements.wave_speed_squared_shear()
                self._shear_version = self.elements.state_version
            c_wave = np.sqrt(c * c + self._shear_c2)
            touching = np.maximum(touching, self._shear_c2 > 0.0)
        else:
            c_wave = c
        kernels.particle_step_bounds(self.h, self.rho0, rho, c_wave, closing, damping,
                                     touching, wave, rate)

    def own_steps(self, policy: StepPolicy, inputs: BoundInputs) -> npt.NDArray[np.float64]:
        """Each owned particle's own step [us] from kept ``inputs``.

        The elements' shear term is the current element state's (a bin plan after the
        step's inelastic update sees what a restart from that state sees).
        """
        n = self.h.shape[0]
        wave, rate = np.empty(n), np.empty(n)
        self.particle_bounds(inputs, wave, rate)
        speed = np.sqrt(np.einsum("ij,ij->i", inputs.velocity, inputs.velocity))
        with np.errstate(divide="ignore"):
            # The skin travel bound, per particle: no particle moves more than half the
            # skin within its own step (its bin's step is what it moves between the
            # evaluations of its terms).
            travel = np.where(speed > 0.0, 0.5 * self.skin / speed, np.inf)
        return np.minimum(policy.particle_steps(wave, rate), travel)

    @contextmanager
    def set_aside(self) -> Iterator[None]:
        """Discard the bounds of the evaluations inside the block, keep those pending.

        For evaluations that must not choose a step: output, checks, a restart's (a step
        depends only on the evaluations of the steps themselves).
        """
        pending, self.pending = self.pending, StepBounds()
        try:
            yield
        finally:
            self.pending = pending

    def take(self, comm: MPI.Comm) -> StepBounds:
        """Global bounds found since the last call, and reset them; collective."""
        out = self.pending.reduce(comm)
        self.pending = StepBounds()
        return out
