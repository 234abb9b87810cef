"""The limits on an explicit step, kept apart so that each gets its own safety factor.

Three bounds, each measured on the state (docs/stability.md):

* **wave** [us]: min over particles of l_i / (c_i + K w_i), the compressed spacing
  l_i = h_i (rho0_i / rho_i)^(1/3) over the sound speed (with the elements' shear stiffness)
  plus K = 3 times the fastest approach of a neighbour within the pair's reach
  (:data:`hybrid_fx.particles.kernels.CLOSING_WEIGHT`). It is multiplied by the Courant
  number.
* **rate** [us]: 1 / lambda_max of the explicit viscosity (eq 27). The viscous forces are
  f_i = -sum_j k_ij (v_i - v_j), a weighted graph Laplacian; by Gershgorin its largest rate is
  at most 2 max_i sum_j k_ij / m_i, so ``rate`` = 1 / (2 max_i sum_j k_ij / m_i). A scheme is
  stable for lambda dt below its real-axis stability interval (2 for RK 2a, 1 for
  kick-drift-kick with predicted velocities), times the viscous safety factor.
* **travel** [us]: half the neighbour skin over the fastest particle's speed, applied as it
  is: no body may jump from outside the neighbour lists into contact within one step.

:class:`StepBounds` is what one rank's evaluations found; :meth:`StepBounds.reduce` is the
one collective.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from mpi4py import MPI

#: Names of the bounds, in the order they are stored and reduced.
NAMES = ("wave", "rate", "travel")


@dataclass
class StepBounds:
    """Step bounds [us] before their safety factors (inf: nothing bounds it yet)."""

    wave: float = np.inf
    rate: float = np.inf
    travel: float = np.inf

    def tighten(self, *, wave: float = np.inf, rate: float = np.inf,
                travel: float = np.inf) -> None:
        """Keep the smaller of each bound and the given one; local."""
        self.wave = min(self.wave, wave)
        self.rate = min(self.rate, rate)
        self.travel = min(self.travel, travel)

    def as_array(self) -> np.ndarray:
        """The bounds in :data:`NAMES` order."""
        return np.array([getattr(self, f.name) for f in fields(self)])

    def reduce(self, comm: MPI.Comm) -> StepBounds:
        """The global minima of every bound; collective (one buffer reduction)."""
        # The pickle-based allreduce cannot take MIN of an array: it fails on the root and
        # leaves the other ranks waiting.
        out = np.empty(len(NAMES))
        comm.Allreduce(self.as_array(), out, op=MPI.MIN)
        return StepBounds(*(float(v) for v in out))

    @property
    def finite(self) -> bool:
        """Whether any bound is finite (a step can be chosen)."""
        return bool(np.isfinite(self.as_array()).any())


@dataclass(frozen=True)
class StepPolicy:
    """How a scheme turns bounds into a step.

    Attributes:
        cfl: Courant number on the wave bound [-].
        rate_interval: The scheme's stability interval on the negative real axis,
            lambda dt < rate_interval [-].
        viscous_safety: Fraction of that interval used [-].
    """

    cfl: float
    rate_interval: float
    viscous_safety: float

    def step(self, b: StepBounds) -> tuple[float, str]:
        """The step [us] and the name of the bound that set it; local."""
        candidates = (self.cfl * b.wave, self.viscous_safety * self.rate_interval * b.rate,
                      b.travel)
        k = int(np.argmin(candidates))
        return float(candidates[k]), NAMES[k]

    def particle_steps(self, wave: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """Each particle's own step [us] from its wave and rate bounds [us]; local.

        The per-particle form of :meth:`step` without the travel bound, which is the whole
        run's (a fast body's skin travel bounds the finest step, not a particle's bin).
        """
        return np.minimum(self.cfl * np.asarray(wave),
                          self.viscous_safety * self.rate_interval * np.asarray(rate))
