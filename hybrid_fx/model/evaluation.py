"""What one evaluation of the model reads and leaves behind: plain records, no behaviour.

* :class:`Dissipation`: the numerical viscosity's and conduction's coefficients;
* :class:`EvaluationInputs`: what the force passes read, owned and local (owned + halo);
* :class:`Fields`: the owned particles' derived fields, for output and diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from hybrid_fx.scene import Numerics


@dataclass(frozen=True)
class Dissipation:
    """Dimensionless coefficients of the numerical viscosity (eq 27) and conduction (eq 30).

    Attributes:
        linear: c_l of every pair but eq 5's [-].
        quadratic: c_q [-].
        conduction: c_k [-].
        linear_contact: c_l of eq 5's pairs, where bodies meet [-].
    """

    linear: float
    quadratic: float
    conduction: float
    linear_contact: float

    @classmethod
    def of(cls, numerics: Numerics) -> Dissipation:
        """The scene's coefficients."""
        return cls(numerics.viscosity_linear, numerics.viscosity_quadratic,
                   numerics.conduction, numerics.viscosity_linear_contact)


@dataclass
class Fields:
    """Owned particles' derived fields at the last evaluation (for output and diagnostics).

    Attributes:
        rho: Density, reference plus eq 5's contact density [g/cm3].
        pressure: EOS pressure [Mbar].
        temperature: EOS temperature [kK].
        sound_speed: EOS sound speed [cm/us].
        internal_energy: Specific internal energy [Mbar cm3/g].
    """

    rho: npt.NDArray[np.float64]
    pressure: npt.NDArray[np.float64]
    temperature: npt.NDArray[np.float64]
    sound_speed: npt.NDArray[np.float64]
    internal_energy: npt.NDArray[np.float64]


@dataclass
class EvaluationInputs:
    """What an evaluation's force passes read: owned and local (owned + halo) arrays.

    Names ending in ``_l`` are local columns (owned rows first, then the halo's).

    Attributes:
        x, v: Owned positions [cm] and velocities [cm/us] (n, 3).
        travel: The skin travel bound at these positions and velocities [us] (global).
        xl, vl: Local positions and velocities.
        mass_l, rho0_l, h_l, nhat_l, cv_l: Local masses [g], reference densities [g/cm3],
            kernel radii [cm], expected reference bonds [-] and specific heats
            [Mbar cm3/(g kK)].
        a_l: Local m P / rho^2 [Mbar cm6/g].
        a_ref_l: The same where eq 4's bond terms count, 0 where they drop out.
        c_l, th_l: Local sound speeds [cm/us] and temperatures [kK].
        g_l, q_l, spring_l, shift_l: The stencil's bond factors (None for eq 4 alone;
            :meth:`hybrid_fx.particles.stencil_density.StencilTerms.factors`).
        rho, c, theta, pressure: Owned density [g/cm3], sound speed [cm/us], temperature
            [kK] and pressure [Mbar].
        stencil_active: Owned particles whose stencil term counts (None for eq 4 alone).
        rebuilds: Neighbour-list rebuilds so far (the lists the passes read).
    """

    x: npt.NDArray[np.float64]
    v: npt.NDArray[np.float64]
    travel: float
    xl: npt.NDArray[np.float64]
    vl: npt.NDArray[np.float64]
    mass_l: npt.NDArray[np.float64]
    rho0_l: npt.NDArray[np.float64]
    h_l: npt.NDArray[np.float64]
    nhat_l: npt.NDArray[np.float64]
    cv_l: npt.NDArray[np.float64]
    a_l: npt.NDArray[np.float64]
    a_ref_l: npt.NDArray[np.float64]
    c_l: npt.NDArray[np.float64]
    th_l: npt.NDArray[np.float64]
    g_l: npt.NDArray[np.float64] | None
    q_l: npt.NDArray[np.float64] | None
    spring_l: npt.NDArray[np.float64] | None
    shift_l: npt.NDArray[np.float64] | None
    rho: npt.NDArray[np.float64]
    c: npt.NDArray[np.float64]
    theta: npt.NDArray[np.float64]
    pressure: npt.NDArray[np.float64]
    stencil_active: npt.NDArray[np.bool_] | None
    rebuilds: int
