"""Yield stress (eq 21) and the one-step plastic strain increment (eqs 16-20, 22); pure.

Per element, with S the eq 19 stress (1 - d) 2 mu Ee and Cp = I + 2 Ep:

    W  = Cp S + S Cp - tr(Cp S + S Cp)/3 I                      (eq 18)
    A  = Cp W + W Cp                                            (eq 17)
    tau = sqrt(tr(S^T S)/2)                                     (eq 20)
    dlambda = (tau - Y) Lambda(tau - Y) / ((1 - d) 2 mu)        (eq 22)
    dEp = dlambda (tr(A^T A)/2)^(-1/2) A                        (eq 16 over one step)

As printed, tau is compared directly with Y (no sqrt(3) between a shear and a tensile yield).
With Ep = 0 and S deviatoric, A = 4 S and the step is an exact radial return: the updated
stress S - (1 - d) 2 mu dEp = (Y/tau) S lies on the yield surface.

Effective plastic strain: eq 16 normalises the flow direction so that
sqrt(dEp:dEp/2) = dlambda, the same norm eq 20 applies to S, and eq 22 measures dlambda in
units where tau = (1 - d) 2 mu sqrt(Ee:Ee/2). The default measure of
:func:`effective_plastic_strain_increment` is therefore dlambda itself (see
:class:`EffectiveStrain` for the alternatives and their factors).
Units: stresses and moduli Mbar, strain rates 1/us, strains and temperatures ratios [-].
"""

from __future__ import annotations

import enum

import numba
import numpy as np
import numpy.typing as npt


def yield_stress(
    *,
    eps_p: npt.ArrayLike,
    strain_rate: npt.ArrayLike,
    theta_h: npt.ArrayLike,
    d: npt.ArrayLike,
    Y0: npt.ArrayLike,
    Ymax: npt.ArrayLike,
    beta0: npt.ArrayLike,
    n: npt.ArrayLike,
    beta1: npt.ArrayLike,
    beta2: npt.ArrayLike,
) -> npt.NDArray[np.float64]:
    """Rate-dependent, work-hardening, thermally softened, damaged yield stress (eq 21); local.

    Y = (1 - d) min{Y0 (1 + beta0 eps_p)^n + beta1 strain_rate, Ymax} max{1 - beta2 theta_h, 0}

    The cap applies to the hardening bracket (the undamaged, cold yield stress), as in the
    Steinberg-Guinan model the Appendix B numbers come from; damage and thermal softening then
    scale it, so Y <= Ymax always and Y falls linearly with theta_h even at saturation.

    Args:
        eps_p: Effective plastic strain [-] (negative values read as 0).
        strain_rate: Effective strain rate [1/us] (negative values read as 0).
        theta_h: Maximum historical homologous temperature theta/theta_melt [-], clipped
            to [0, 1].
        d: Deviatoric damage [-], in [0, 1].
        Y0: Reference yield stress [Mbar].
        Ymax: Maximum yield stress [Mbar].
        beta0: Strain hardening modulus [-].
        n: Strain hardening exponent [-].
        beta1: Strain rate hardening modulus [Mbar us].
        beta2: Thermal softening modulus [-].

    Returns:
        Y [Mbar], broadcast shape of the arguments.
    """
    eps = np.maximum(np.asarray(eps_p, dtype=np.float64), 0.0)
    rate = np.maximum(np.asarray(strain_rate, dtype=np.float64), 0.0)
    th = np.clip(np.asarray(theta_h, dtype=np.float64), 0.0, 1.0)
    hardened = np.asarray(Y0) * (1.0 + np.asarray(beta0) * eps) ** np.asarray(n)
    cold = np.minimum(hardened + np.asarray(beta1) * rate, np.asarray(Ymax))
    # beta2 > 1 would make the softening factor negative below melt: a yield stress is >= 0.
    soft = np.maximum(1.0 - np.asarray(beta2) * th, 0.0)
    return (1.0 - np.asarray(d, dtype=np.float64)) * cold * soft


def effective_stress(S: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Effective stress tau = sqrt(tr(S^T S)/2) of eq 20; local.

    Args:
        S: Stresses [Mbar], (..., 3, 3).

    Returns:
        tau [Mbar], (...).
    """
    S = np.asarray(S, dtype=np.float64)
    return np.sqrt(0.5 * np.einsum("...ij,...ij->...", S, S))


def plastic_increment(
    *,
    S: npt.ArrayLike,
    Ep: npt.ArrayLike,
    Y: npt.ArrayLike,
    mu: npt.ArrayLike,
    d: npt.ArrayLike,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """One-step plastic strain increment of eqs 16-20 and 22; local.

    Args:
        S: Eq 19 stresses (1 - d) 2 mu Ee [Mbar], (n, 3, 3).
        Ep: Plastic strain tensors [-], (n, 3, 3), symmetric.
        Y: Yield stresses [Mbar], (n,).
        mu: Shear moduli [Mbar], (n,).
        d: Deviatoric damage [-], (n,); fully damaged elements (d >= 1) do not flow.

    Returns:
        dEp: (n, 3, 3) plastic strain increments [-]; zero where dlambda = 0 or A = 0.
        dlambda: (n,) eq 22 multipliers [-], >= 0, so that sqrt(dEp:dEp/2) = dlambda; set to 0
            where A = 0 (an isotropic Cp S + S Cp has no flow direction, so nothing flows).
    """
    S = np.ascontiguousarray(S, dtype=np.float64)
    lead = S.shape[:-2]
    S = S.reshape(-1, 3, 3)
    n = S.shape[0]
    Ep = np.ascontiguousarray(np.broadcast_to(Ep, lead + (3, 3)), dtype=np.float64)
    Y, mu, d = (np.ascontiguousarray(np.broadcast_to(a, lead), dtype=np.float64).reshape(n)
                for a in (Y, mu, d))
    dEp, dlambda = np.zeros((n, 3, 3)), np.zeros(n)
    # tau as effective_stress computes it, so that "tau > Y" means the same here as in the
    # callers that select the yielding elements with it.
    _plastic_increment_kernel(S, effective_stress(S), Ep.reshape(n, 3, 3), Y, mu, d, dEp,
                              dlambda)
    return dEp.reshape(lead + (3, 3)), dlambda.reshape(lead)


@numba.njit(cache=True, error_model="numpy")
def _plastic_increment_kernel(S, tau, Ep, Y, mu, d, dEp, dlambda):
    """:func:`plastic_increment` element by element, into zeroed dEp and dlambda; local."""
    cp = np.empty((3, 3))
    sym = np.empty((3, 3))
    A = np.empty((3, 3))
    for e in range(S.shape[0]):
        for i in range(3):
            for j in range(3):
                cp[i, j] = 2.0 * Ep[e, i, j] + (1.0 if i == j else 0.0)
        over = tau[e] - Y[e]
        modulus = (1.0 - d[e]) * 2.0 * mu[e]
        if not (over > 0.0 and modulus > 0.0):
            continue
        for i in range(3):  # Cp S + S Cp = (Cp S) + (Cp S)^T for symmetric S and Cp
            for j in range(3):
                sym[i, j] = 0.0
                for k in range(3):
                    sym[i, j] += cp[i, k] * S[e, k, j] + cp[j, k] * S[e, k, i]
        third = (sym[0, 0] + sym[1, 1] + sym[2, 2]) / 3.0
        for i in range(3):
            sym[i, i] -= third  # now W (eq 18)
        a2 = 0.0
        for i in range(3):  # A = Cp W + W Cp = (Cp W) + (Cp W)^T, W symmetric
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += cp[i, k] * sym[k, j] + cp[j, k] * sym[k, i]
                A[i, j] = s
                a2 += s * s
        norm = np.sqrt(0.5 * a2)
        if norm > 0.0:
            dl = over / modulus
            dlambda[e] = dl
            for i in range(3):
                for j in range(3):
                    dEp[e, i, j] = dl / norm * A[i, j]


class EffectiveStrain(enum.Enum):
    """Scalar measures of a plastic strain increment dEp, as multiples of sqrt(dEp:dEp/2)."""

    #: sqrt(dEp:dEp/2) = dlambda: eq 16's own multiplier, measured in eq 20's norm (default).
    MULTIPLIER = 1.0
    #: sqrt(2/3 dEp:dEp) = 2/sqrt(3) dlambda: von Mises, conjugate to sqrt(3/2 S:S).
    VON_MISES = 2.0 / np.sqrt(3.0)
    #: sqrt(2 dEp:dEp) = 2 dlambda: work-conjugate to tau (S:dEp = tau * this, for Cp = I).
    WORK_CONJUGATE = 2.0


def effective_plastic_strain_increment(
    dEp: npt.ArrayLike, measure: EffectiveStrain = EffectiveStrain.MULTIPLIER
) -> npt.NDArray[np.float64]:
    """Effective plastic strain increment, the eps_p that eq 21 hardens with; local.

    The default is the flow rule's multiplier, sqrt(dEp:dEp/2) = dlambda: eq 16 normalises its
    direction in the norm eq 20 applies to S, and eq 22 converts tau - Y into dlambda with the
    factor (1 - d) 2 mu that links tau to sqrt(Ee:Ee/2). Hardening thus integrates exactly the
    scalar the one-step procedure produces, measured like tau. In simple shear gamma this is
    gamma/2 (the tensor shear strain). :class:`EffectiveStrain` gives the von Mises and the
    work-conjugate measures (factors 1.155 and 2), which a failure strain or a hardening
    curve calibrated in those terms would need.

    Args:
        dEp: Plastic strain increments [-], (..., 3, 3).
        measure: Which scalar measure.

    Returns:
        (...) increments [-], >= 0.
    """
    dEp = np.asarray(dEp, dtype=np.float64)
    return measure.value * np.sqrt(0.5 * np.einsum("...ij,...ij->...", dEp, dEp))
