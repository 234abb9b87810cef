"""The particles' thermodynamic state: each material's EOS, and the entropy variable X; local.

The state carries X = exp(s / c_v) per particle (:mod:`hybrid_fx.model`); the EOS of
:mod:`hybrid_fx.eos` takes the specific entropy s. :class:`MaterialState` holds the EOS of
every material stacked for the compiled pass, and converts between s, X and the total entropy
S = m c_v ln X.
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from hybrid_fx.eos import EquationOfState, eos_arrays, stack_tables
from hybrid_fx.materials import Material

#: Floor of the entropy variable X = exp(s/c_v): conduction may cool a particle, never to 0 K.
X_MIN = 1e-300


@numba.njit(cache=True, parallel=True)
def _specific_entropy(cv, x, x_min, out):
    for i in numba.prange(x.shape[0]):  # on the threads: it is on every evaluation's path
        xi = x[i] if not x[i] < x_min else x_min  # a NaN stays NaN
        out[i] = cv[i] * np.log(xi)


class MaterialState:
    """Each owned particle's EOS and specific heat, from the materials it is made of.

    Args:
        materials: Materials in material order.
        material: Material index of each owned particle (n,).
        mass: Mass of each owned particle [g] (n,).
    """

    def __init__(self, materials: list[Material], material: npt.NDArray[np.int32],
                 mass: npt.NDArray[np.float64]):
        if material.shape != mass.shape:
            raise ValueError(f"material and mass must have one entry per particle, got "
                             f"shapes {material.shape} and {mass.shape}")
        #: Each material's EOS, in material order (for the phase fractions, tests).
        self.eos = [EquationOfState(m.reference_table()) for m in materials]
        self.params, self.tables, self.grids = stack_tables([e.reference for e in self.eos])
        self.material = material
        self.mass = mass
        #: Specific heat of each owned particle [Mbar cm3/(g kK)].
        self.cv = np.array([m.specific_heat for m in materials])[material]

    def specific_entropy(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """S = c_v ln X of each owned particle [Mbar cm3/(g kK)] from its X (n,)."""
        out = np.empty(x.shape[0])
        _specific_entropy(self.cv, x, X_MIN, out)
        return out

    def entropy(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Total entropy S = m c_v ln X of each owned particle [Mbar cm3/kK] from X (n,)."""
        return self.mass * self.specific_entropy(x)

    def entropy_variable(self, entropy: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """X = exp(S / (m c_v)) of each owned particle for its total entropy S (n,)."""
        return np.exp(entropy / (self.mass * self.cv))

    def evaluate(self, rho: npt.NDArray[np.float64], x: npt.NDArray[np.float64]
                 ) -> tuple[npt.NDArray[np.float64], ...]:
        """(u, P, theta, c) of the owned particles at density rho [g/cm3] and X (n,).

        Units: u [Mbar cm3/g], P [Mbar], theta [kK], c [cm/us]. Never raises: a state off
        the EOS gives non-finite values, which the model's checks report.
        """
        n = rho.shape[0]
        u, p, theta, c = (np.empty(n) for _ in range(4))
        eos_arrays(self.material, rho, self.specific_entropy(x), self.params, self.tables,
                   self.grids, u, p, theta, c)
        return u, p, theta, c
