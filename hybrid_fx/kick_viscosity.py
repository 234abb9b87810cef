"""What the kicks of kick-drift-kick do with the viscosity of the last evaluation.

Two ways (``numerics.viscosity_update``), both exact in energy:

* "rates": the viscous forces are in the rates; after each kick :func:`exact_heating`
  replaces the heat the rates credited by the work the viscous impulses really did;
* "kick": the viscous forces are not in the rates; :func:`relax` applies them as a limited
  pair relaxation (:mod:`hybrid_fx.particles.viscous_relaxation`) with its heat.

Both read the pair coefficients of the evaluation that gave the kick's rates (a
:class:`ViscousRecord`, kept by :class:`hybrid_fx.model.ParticleModel`) and credit heat to
the entropy variable exactly at fixed density, dX = dE / (m c_v theta_s)
(:mod:`hybrid_fx.eos`). Collective through the halo exchange of the neighbourhood.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hybrid_fx.neighbourhood import Neighbourhood
from hybrid_fx.particles import kernels, viscous_relaxation


@dataclass
class ViscousRecord:
    """What the kicks need of an evaluation.

    Attributes:
        coef: Viscous coefficient of each pair [g/us] (0: not viscous).
        velocity: Local (owned + halo) velocities the forces were evaluated with [cm/us].
        dissipation: Owned particles' viscous heating rate at those velocities
            [Mbar cm3/us].
        theta_s: Owned particles' theta / X, the temperature per unit X [kK].
        damping: Owned particles' viscous rate sum_j coef_ij / m_i [1/us].
    """

    coef: npt.NDArray[np.float64]
    velocity: npt.NDArray[np.float64]
    dissipation: npt.NDArray[np.float64]
    theta_s: npt.NDArray[np.float64]
    damping: npt.NDArray[np.float64]


def exact_heating(nbr: Neighbourhood, mass: npt.NDArray[np.float64],
                  cv: npt.NDArray[np.float64], rec: ViscousRecord,
                  v_mid: npt.NDArray[np.float64], duration: float) -> npt.NDArray[np.float64]:
    """The entropy-variable change that makes a kick's viscous heating exact; collective.

    A kick credits each particle D_i * ``duration`` of viscous heat through dX/dt (D_i
    from the forces' velocities). The kinetic energy the viscous impulses actually remove
    is their work at the kick's midpoint velocities ``v_mid`` (owned, (n, 3) [cm/us]), each
    pair's shared by mass as the rates' dissipation is. Returns the owned particles' dX
    that replaces the one by the other.

    Args:
        nbr: The neighbourhood the record's pairs belong to.
        mass: Owned particles' masses [g].
        cv: Their specific heats [Mbar cm3/(g kK)].
        rec: The record of the evaluation that gave the kick's rates.
        v_mid: The kick's midpoint velocities [cm/us].
        duration: The kick's duration [us].
    """
    n = mass.shape[0]
    vm = nbr.local(np.ascontiguousarray(v_mid))
    power = np.zeros(vm.shape[0])
    kernels.viscous_work(nbr.pi, nbr.pj, rec.coef, rec.velocity, vm, nbr.columns[0], power)
    return (power[:n] - rec.dissipation) * duration / (mass * cv * rec.theta_s)


def relax(nbr: Neighbourhood, mass: npt.NDArray[np.float64], cv: npt.NDArray[np.float64],
          rec: ViscousRecord, y: npt.NDArray[np.float64], duration: float
          ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The viscous impulses of a relaxation of ``duration`` [us] and their heat; collective.

    At the velocities of the blocked state ``y`` (n, 7), with the halo's velocities and
    viscous rates from their owners. Returns the owned particles' momentum changes (n, 3)
    [g cm/us] and dX (n,). Arguments as :func:`exact_heating`.
    """
    n = mass.shape[0]
    vd = nbr.local(np.column_stack([y[:, 3:6] / mass[:, None], rec.damping]))
    vl, dl = np.ascontiguousarray(vd[:, :3]), np.ascontiguousarray(vd[:, 3])
    impulse, heat = np.zeros((vl.shape[0], 3)), np.zeros(vl.shape[0])
    viscous_relaxation.relaxation_impulses(nbr.pi, nbr.pj, rec.coef, dl, duration, vl, mass,
                                           impulse, heat)
    return impulse[:n], heat[:n] / (mass * cv * rec.theta_s)
