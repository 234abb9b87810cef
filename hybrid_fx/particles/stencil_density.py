"""The reference densities that read a particle's stencil of reference bonds; local.

Two forms share the stencil (A_i^-1 and the usable flags, found at rest) and the bond forces
of :func:`hybrid_fx.particles.deformation.bond_forces`:

* ``"deformation_gradient"``: max(eq 4, rho0 + w (rho0 / det F - rho0)), eq 4's own bond
  terms off where the gradient wins (:mod:`.deformation`);
* ``"affine_corrected"``: eq 4 plus a correction that makes it exact under every affine
  deformation, eq 4's bond terms always on (:mod:`.affine_correction`).

The model calls :meth:`StencilDensity.evaluate` once per evaluation on the owned and halo
positions, then :meth:`StencilTerms.factors` once the pressures are known; what goes to the
halo and the pair kernels is the same for both forms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from hybrid_fx.particles import affine_correction, deformation
from hybrid_fx.threads import zeros

#: The density models that use a stencil.
STENCIL_FORMS = ("deformation_gradient", "affine_corrected")


@numba.njit(cache=True, parallel=True)
def _scaled_products(a, m1, m2, out):
    """out[i] = a_i m1_i m2_i, row-major (n, 9), for (n,) a and (n, 3, 3) m1, m2."""
    for i in numba.prange(a.shape[0]):
        for r in range(3):
            for c in range(3):
                out[i, 3 * r + c] = a[i] * (m1[i, r, 0] * m2[i, 0, c] + m1[i, r, 1] * m2[i, 1, c]
                                            + m1[i, r, 2] * m2[i, 2, c])


@dataclass
class StencilTerms:
    """One evaluation's stencil density of the owned particles, and what its forces need.

    Attributes:
        rho_ref: Reference density (eq 4 with the stencil term) [g/cm3].
        active: Where the stencil term counts (it then carries force through the bonds).
        a_inv: (n, 3, 3) A_i^-1 [1/cm2].
        eq4_off: Where the density does not depend on eq 4's bonds, whose terms then drop
            out: where the max form's gradient density wins, and where the affine
            correction's density is held at rho0.
        weight: (n,) q_i / a_i [g/cm3], the factor of the fade's bond term.
        gradient: (n, 3, 3) G_i / a_i before A^-1 [g/cm3].
        spring: (n,) the non-affinity fade's central bond factor per unit a [g/cm5]
            (:func:`hybrid_fx.particles.deformation.bond_forces`; 0 for the max form).
        nonaffinity: (n,) eta_i of the affine correction, its translation left out (0 for
            the max form) [-].
        shift: (n, 3) the translation's bond factor per unit a [g/cm4]: every bond of i
            pushes its far end by -a_i shift_i (0 for the max form;
            :func:`hybrid_fx.particles.affine_correction.affine_stencil`).
    """

    rho_ref: npt.NDArray[np.float64]
    active: npt.NDArray[np.bool_]
    a_inv: npt.NDArray[np.float64]
    eq4_off: npt.NDArray[np.bool_]
    weight: npt.NDArray[np.float64]
    gradient: npt.NDArray[np.float64]
    spring: npt.NDArray[np.float64]
    nonaffinity: npt.NDArray[np.float64]
    shift: npt.NDArray[np.float64]

    @property
    def count(self) -> int:
        """Owned particles whose stencil term counts."""
        return int(np.count_nonzero(self.active))

    def factors(self, a: npt.NDArray[np.float64]
                ) -> tuple[npt.NDArray[np.float64], ...]:
        """(a_ref, q, G (n, 9), spring, shift (n, 3)) for the pair and bond kernels.

        Given a = m P / rho^2 of the owned particles.
        """
        g = np.empty((a.shape[0], 9))
        _scaled_products(a, self.gradient, self.a_inv, g)
        a_ref = np.where(self.eq4_off, 0.0, a)
        return a_ref, a * self.weight, g, a * self.spring, a[:, None] * self.shift


class StencilDensity:
    """A_i^-1 and usable stencils at rest, and the stencil density of each evaluation.

    Args:
        form: One of :data:`STENCIL_FORMS`.
        a_inv: (n, 3, 3) A_i^-1 of the owned particles [1/cm2].
        usable: Which owned particles' stencils may be used.
        trace_a: tr A_i = sum_j |D_ij|^2 of the owned particles [cm2].
        nonaffine_fade: The non-affinity where the affine correction starts to fade and
            where it is gone [-].
        crush_fade: The compression rho0 / det F where it starts to fade and where it is
            gone [-].
        sublattice_stiffness: kappa, the density of a stencil's translation against its
            neighbours per unit of its misfit, in rho0 [-]
            (:data:`hybrid_fx.particles.affine_correction.SUBLATTICE_STIFFNESS`).
    """

    def __init__(self, form: str, a_inv: npt.NDArray[np.float64],
                 usable: npt.NDArray[np.bool_], trace_a: npt.NDArray[np.float64], *,
                 nonaffine_fade: tuple[float, float] = affine_correction.NONAFFINE_FADE,
                 crush_fade: tuple[float, float] = affine_correction.CRUSH_FADE,
                 sublattice_stiffness: float = affine_correction.SUBLATTICE_STIFFNESS):
        if form not in STENCIL_FORMS:
            raise ValueError(f"form must be one of {STENCIL_FORMS}, got {form!r}")
        self.form = form
        self.a_inv = a_inv
        self.usable = usable
        self.trace_a = trace_a
        self.nonaffine_fade = nonaffine_fade
        self.crush_fade = crush_fade
        self.sublattice_stiffness = sublattice_stiffness

    @classmethod
    def at_rest(cls, form: str, pi: npt.NDArray[np.int32], pj: npt.NDArray[np.int32],
                r0: npt.NDArray[np.float64], xl: npt.NDArray[np.float64], *, size_local: int,
                nhat: npt.NDArray[np.float64]) -> StencilDensity:
        """From the pair list at rest (every reference bond present) and local positions."""
        n = size_local
        bonds = deformation.reference_bonds(pi, pj, r0, size_local=n)
        a_sum = np.zeros((n, 3, 3))
        count = np.zeros(n, dtype=np.int64)
        deformation.bond_sums(bonds, xl, xl, a_sum, count, np.ones(n))
        imbalance = deformation.stencil_imbalance(pi, pj, r0, xl)
        a_inv, usable = deformation.stencil_inverse(a_sum, count, nhat, imbalance[:n])
        trace_a = np.trace(a_sum, axis1=1, axis2=2).copy()
        return cls(form, a_inv, usable, trace_a)

    def evaluate(self, bonds: deformation.Bonds, xl: npt.NDArray[np.float64],
                 x0: npt.NDArray[np.float64], rho_kernel: npt.NDArray[np.float64], *,
                 nhat: npt.NDArray[np.float64], rho0_local: npt.NDArray[np.float64]
                 ) -> StencilTerms:
        """The owned particles' stencil density at local positions ``xl``.

        Args:
            bonds: The owned particles' reference bonds in the current pair list
                (:func:`hybrid_fx.particles.deformation.reference_bonds`).
            xl: Owned and halo positions [cm].
            x0: Owned and halo reference positions [cm].
            rho_kernel: The owned particles' eq 4 reference density [g/cm3].
            nhat: Reference bonds expected per owned particle.
            rho0_local: Reference density of the owned and halo particles [g/cm3].
        """
        n = rho_kernel.shape[0]
        rho0 = np.ascontiguousarray(rho0_local[:n])
        rho_kernel = np.ascontiguousarray(rho_kernel)
        if self.form == "deformation_gradient":
            b, count, w = zeros((n, 3, 3)), np.zeros(n, dtype=np.int64), np.ones(n)
            deformation.bond_sums(bonds, xl, x0, b, count, w)
            f_inv_t = zeros((n, 3, 3))
            rho_eff, weighted, excess = np.zeros(n), np.zeros(n), np.zeros(n)
            deformation.gradient_density(b, self.a_inv, self.usable, count, nhat, w, rho0,
                                         rho_kernel, rho_eff, weighted, excess, f_inv_t)
            active = rho_eff > 0.0
            return StencilTerms(np.where(active, rho_eff, rho_kernel), active, self.a_inv,
                                active, excess, weighted[:, None, None] * f_inv_t, np.zeros(n),
                                np.zeros(n), np.zeros((n, 3)))
        # Affine-corrected eq 4 of the owned particles; the halo's own ranks find theirs, and
        # their bond forces arrive through G and q on the halo. One pass writes every entry
        # of every output (F and F^-T are read where active only).
        b, f, f_inv_t = np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((n, 3, 3))
        count, w = np.empty(n, dtype=np.int64), np.empty(n)
        rho_f, active = np.empty(n), np.empty(n, dtype=np.bool_)
        k, dk_df, resid = np.empty(n), np.empty((n, 3, 3)), np.empty(n)
        misfit_sum, bond_sum_0 = np.empty((n, 3)), np.empty((n, 3))
        correction, dcorr = np.empty(n), np.empty((n, 3, 3))
        spring, eta, shift = np.empty(n), np.empty(n), np.empty((n, 3))
        affine_correction.affine_stencil(bonds, xl, x0, self.a_inv, self.usable, nhat,
                                         np.ascontiguousarray(rho0_local), self.trace_a,
                                         *self.nonaffine_fade, *self.crush_fade,
                                         self.sublattice_stiffness, b, count, w, f, f_inv_t,
                                         rho_f, active, k, dk_df, resid, misfit_sum,
                                         bond_sum_0, correction, dcorr, spring, eta, shift)
        active &= eta < self.nonaffine_fade[1]
        # The particle terms carry compression only: where the correction would take the
        # density below rho0 (a sheared, flowing stencil whose bonds have relaxed while F
        # still reads the shear) it is held at rho0, and depends on nothing.
        floor = active & (rho_kernel + correction < rho0)
        correction[floor] = rho0[floor] - rho_kernel[floor]
        dcorr[floor] = 0.0
        spring[floor] = 0.0
        shift[floor] = 0.0
        weight = np.where(floor, 0.0, correction)
        return StencilTerms(rho_kernel + correction, active, self.a_inv, floor, weight,
                            dcorr, spring, eta, shift)
