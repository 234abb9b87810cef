"""The right-hand side split by step bins: each bin's terms apart (docs/step_bins.md).

With step bins (:mod:`hybrid_fx.solvers.binned_verlet`) each term of
:class:`hybrid_fx.model.ParticleModel` is kicked at its own period, so an evaluation must
give the forces and entropy rates of each bin's terms apart, ``rows[k]`` (n, 7):

* particle i's pressure and stencil terms are in i's bin;
* a pair's viscosity and conduction, and an element's shear and tension, are in the finest
  bin of their particles.

The bins' rows add up to the model's rates (to round-off). Density and EOS come from the
model's evaluation for every particle; the force passes skip the terms of the bins not at
a boundary.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from hybrid_fx.kick_viscosity import ViscousRecord
from hybrid_fx.model import BLOCK, X_MIN, EvaluationInputs, ParticleModel
from hybrid_fx.particles import kernels, state
from hybrid_fx.threads import zeros


class BinnedRates:
    """The terms of a :class:`ParticleModel` by step bin; collective through the model.

    Args:
        model: The right-hand side whose terms are split (viscosity in the rates).

    Raises:
        ValueError: If the model's viscosity is not in the rates.
    """

    def __init__(self, model: ParticleModel):
        if model.viscosity_update != "rates":
            raise ValueError("step bins need numerics.viscosity_update = 'rates'")
        self.model = model
        #: The owned particles' step bins.
        self.level = np.zeros(model.size_local, dtype=np.int64)
        #: Element forces of each bin 0..top in the last evaluation.
        self.element_force_levels: list[npt.NDArray[np.float64]] = []
        # The last evaluation's inputs, its local bins and state, for its terms regrouped.
        self._last: tuple[EvaluationInputs, npt.NDArray[np.int64],
                          npt.NDArray[np.float64]] | None = None

    def rates_by_level(self, t: float, y: npt.NDArray[np.float64], top: int,
                       occupied: npt.NDArray[np.bool_] | None = None
                       ) -> npt.NDArray[np.float64]:
        """The rates of the terms of each step bin 0..top, (top + 1, n, 7); collective.

        Row k holds the forces and entropy rates of the terms in bin k (:attr:`level`).
        The terms of the bins above ``top`` are not computed, nor those of the bins that
        ``occupied`` (the same on every rank) marks empty (zero rows). Also tightens the
        model's bounds (complete only for the particles of bins 0..top: every pair and
        element of theirs is in some computed bin) and keeps its viscous record for kicks
        that weight bin k by 2^k.
        """
        model = self.model
        ev, (lev,) = model.evaluation_inputs(t, y, (self.level.astype(np.float64),))
        level_l = lev.astype(np.int64)
        rows, closing, damping, touching = self._passes(y, ev, level_l, top, occupied)
        model.record_bounds(ev, closing, damping, touching)
        if not model.first_bad_field:  # (the rows' sum only while it can be needed)
            model.note_fields(t, y, ev, rows[:, :, 3:6].sum(axis=0))
        self._last = (ev, level_l, y)
        return rows

    def regrouped_rates(self, top: int, occupied: npt.NDArray[np.bool_] | None = None
                        ) -> npt.NDArray[np.float64]:
        """The last evaluation's terms grouped by the current :attr:`level`; collective.

        For the first kick after the bins changed (the terms are those of the last
        :meth:`rates_by_level`, at its state; the elements' with their current state).
        """
        assert self._last is not None, "no evaluation by bins yet"
        ev, _, y = self._last
        nb = self.model.nbr
        if ev.rebuilds != nb.rebuilds:
            raise RuntimeError("the pair lists changed since the evaluation to regroup")
        (lev,) = nb.local_columns((self.level.astype(np.float64),))
        level_l = lev.astype(np.int64)
        self._last = (ev, level_l, y)
        return self._passes(y, ev, level_l, top, occupied)[0]

    @property
    def last_positions_local(self) -> npt.NDArray[np.float64]:
        """Owned and halo positions [cm] of the last evaluation (its pair lists)."""
        assert self._last is not None, "no evaluation by bins yet"
        return self._last[0].xl

    def _passes(self, y: npt.NDArray[np.float64], ev: EvaluationInputs,
                level_l: npt.NDArray[np.int64], top: int,
                occupied: npt.NDArray[np.bool_] | None
                ) -> tuple[npt.NDArray[np.float64], ...]:
        """The per-bin force passes, rows (top + 1, n, 7), and the step-bound sums."""
        model = self.model
        n, nb = model.size_local, model.nbr
        nl = ev.xl.shape[0]
        closing, damping, touching = (np.zeros(nl) for _ in range(3))
        in_pass = np.zeros(nl)  # the kernel's damping, split over passes: summed below instead
        visc_coef = np.zeros(nb.pi.shape[0])
        rows = np.empty((top + 1, n, BLOCK))
        theta_s = np.empty(n)
        weighted_diss = np.zeros(n)
        element_forces = (model.elements.forces_by_level(ev.x, top, occupied)
                          if model.elements is not None else [])
        for k in range(top + 1):
            if occupied is not None and not occupied[k]:
                rows[k] = 0.0
                continue
            force = zeros((nl, 3))
            diss, heat = np.zeros(nl), np.zeros(nl)
            model.particle_passes(ev, force, diss, heat, closing, in_pass, visc_coef, touching,
                                  level=level_l, pass_level=k)
            if element_forces:
                force[:n] += element_forces[k]
            state.pack_rates(ev.v, force, diss, heat, model.particles.mass, model.cv,
                             ev.theta, y, X_MIN, rows[k], theta_s)
            weighted_diss += np.ldexp(1.0, k) * diss[:n]
        self.element_force_levels = element_forces
        # The viscous rates, pair by pair in list order: the same sums whatever the bins.
        kernels.pair_damping(nb.pi, nb.pj, visc_coef, ev.mass_l, damping)
        # A kick weights bin k by 2^k: so do the record's coefficients and heating.
        pair_level = np.minimum(level_l[nb.pi], level_l[nb.pj])
        model.viscous = ViscousRecord(visc_coef * np.ldexp(1.0, pair_level), ev.vl,
                                      weighted_diss, theta_s, damping[:n])
        return rows, closing, damping, touching

    def after_step(self, y: npt.NDArray[np.float64], top: int, finest: float, t: float,
                   rows: npt.NDArray[np.float64],
                   occupied: npt.NDArray[np.bool_] | None = None, *,
                   step_level: int = 0) -> npt.NDArray[np.float64] | None:
        """The element updates of bins 0..top at the end of their steps; the new state or None.

        As :meth:`ParticleModel.after_step`, for the elements of bins k <= top only, each
        for its own step 2^k ``finest`` [us]. The fixed-steps law counts steps of bin
        ``step_level`` (the step the bounds asked for): an update of bin k stands for
        2^(k - step_level) of them. The rows of those bins (:meth:`rates_by_level`) get
        the change in their element forces. Collective.
        """
        model = self.model
        el = model.elements
        if el is None:
            return None
        assert model.fields is not None
        mass = model.particles.mass
        released = el.inelastic_update(
            np.ascontiguousarray(y[:, :3]), model.fields.temperature,
            np.ldexp(finest, el.level),
            v=(y[:, 3:6] / mass[:, None] if el.rate_dependent else None),
            due=el.level <= top, step_weight=np.ldexp(1.0, el.level - step_level),
            by_level=top, occupied=occupied)
        model.check_elements(t)
        new = el.updated_forces_by_level
        for k in range(top + 1):
            state.add_force_change(rows[k], new[k], self.element_force_levels[k])
        self.element_force_levels = new
        return model.released_to_entropy(y, released)
