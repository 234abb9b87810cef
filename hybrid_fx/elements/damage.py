"""Damage increments of eqs 23-26 and Tuler-Butcher's, the spall criterion's principal stress.

Pure numpy.

Every increment is clipped so that damage + increment stays in [0, 1]. The unit step is taken
as Lambda(x) = 1 for x > 0 and 0 otherwise: a criterion met with equality does not yet damage,
so that zero thresholds leave undisturbed material (P = 0, eps_p = 0) intact.

Eq 23 combines two criteria for the deviatoric damage d; each is one call of
:func:`fixed_steps_increment`, and their eq 23 combination is the larger:

    dd = np.maximum(fixed_steps_increment(history_max=sigma_hist, threshold=sigma_sp, ...),
                    fixed_steps_increment(history_max=eps_p_hist, threshold=eps_f, ...))

with sigma the largest eigenvalue of the eq 19 stress (:func:`max_principal`).
Units: stresses and pressures Mbar, speeds cm/us, lengths cm, times us.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def _room(damage: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """How much damage is left to accumulate, 1 - damage, in [0, 1]."""
    return 1.0 - np.clip(np.asarray(damage, dtype=np.float64), 0.0, 1.0)


def fixed_steps_increment(
    *,
    history_max: npt.ArrayLike,
    threshold: npt.ArrayLike,
    n_f: int,
    damage: npt.ArrayLike,
) -> npt.NDArray[np.float64]:
    """Damage increment over a fixed number of steps once a criterion is met (eqs 23, 24); local.

    Increment = Lambda(history_max - threshold) / n_f, limited to 1 - damage. Because the
    historical maximum never decreases, an element that has met the criterion fails after n_f
    steps whatever its later loading.

    Args:
        history_max: Maximum historical value of the criterion's variable (principal stress
            [Mbar], effective plastic strain [-] or tensile pressure [Mbar]).
        threshold: The criterion's critical value, in the same unit (sigma_sp, eps_f or P^c).
        n_f: Number of steps from first meeting the criterion to failure, >= 1.
        damage: Current damage d or D [-].

    Returns:
        Increments [-], >= 0, broadcast shape of the arguments.

    Raises:
        ValueError: If n_f < 1.
    """
    if n_f < 1:
        raise ValueError(f"n_f: expected a number of steps >= 1, got {n_f}")
    met = np.asarray(history_max, dtype=np.float64) > np.asarray(threshold, dtype=np.float64)
    return np.minimum(np.where(met, 1.0 / n_f, 0.0), _room(damage))


def rate_form_increment(
    *,
    P: npt.ArrayLike,
    Pc: npt.ArrayLike,
    c_s: npt.ArrayLike,
    h: npt.ArrayLike,
    dt: float | npt.NDArray[np.float64],
    D: npt.ArrayLike,
) -> npt.NDArray[np.float64]:
    """Rate-dependent normal damage over one step, eq 25 times dt; local.

    Increment = dt c_s / h Lambda(P - Pc), limited to 1 - D: a crack front crossing the
    particle radius at the sound speed.

    Args:
        P: Element tensile pressure [Mbar] (positive in tension).
        Pc: Critical pressure [Mbar].
        c_s: Local sound speed [cm/us].
        h: Local particle radius [cm].
        dt: Step [us] (or each element's, with step bins).
        D: Current normal damage [-].

    Returns:
        Increments [-], >= 0.
    """
    tension = np.asarray(P, dtype=np.float64) > np.asarray(Pc, dtype=np.float64)
    rate = np.asarray(c_s, dtype=np.float64) / np.asarray(h, dtype=np.float64)
    return np.minimum(np.where(tension, dt * rate, 0.0), _room(D))


def limiting_increment(
    *, P: npt.ArrayLike, Pc: npt.ArrayLike, D: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Normal damage increment that limits the tensile pressure to Pc (eq 26); local.

    Increment = (1 - D) (P - Pc)/P Lambda(P - Pc). P must be the element's current, damaged
    tensile pressure, proportional to (1 - D) (as from
    :func:`hybrid_fx.elements.pyramid.mean_tensile_pressure`): then the pressure after the
    increment, P (1 - D - dD)/(1 - D), is exactly Pc.

    Args:
        P: Element tensile pressure [Mbar] (positive in tension).
        Pc: Critical pressure [Mbar], >= 0.
        D: Current normal damage [-].

    Returns:
        Increments [-], in [0, 1 - D].
    """
    P = np.asarray(P, dtype=np.float64)
    Pc = np.asarray(Pc, dtype=np.float64)
    over = (P > Pc) & (P > 0.0)
    frac = np.where(over, (P - Pc) / np.where(over, P, 1.0), 0.0)
    room = _room(D)
    return np.minimum(room * frac, room)


def tuler_butcher_increment(
    *,
    P: npt.ArrayLike,
    threshold: npt.ArrayLike,
    exponent: npt.ArrayLike,
    impulse: npt.ArrayLike,
    dt: float | npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """Increment of the Tuler-Butcher damage integral over one step, as a fraction of K; local.

    Tuler & Butcher (1968) fail a material when the integral over time of
    (sigma - sigma0)^lambda, taken while sigma > sigma0, reaches K. This is the step's part of
    it, dt (P - sigma0)^lambda Lambda(P - sigma0) / K, so that failure comes when the sum
    reaches 1: a tension held at P fails in K / (P - sigma0)^lambda, a time that has nothing
    to do with the cell size or the step, and a brief peak does not fail unless its impulse
    does. The rectangle rule at the step's end, like the rate law's (eq 25).

    Args:
        P: Element tensile pressure [Mbar] (positive in tension).
        threshold: sigma0, the tension below which no damage accrues [Mbar], >= 0.
        exponent: lambda [-], >= 0 (0: the time spent above sigma0 is what counts).
        impulse: K [Mbar^lambda us], > 0.
        dt: Step [us] (or each element's, with step bins).

    Returns:
        Increments [-], >= 0, broadcast shape of the arguments.
    """
    excess = np.asarray(P, dtype=np.float64) - np.asarray(threshold, dtype=np.float64)
    over = excess > 0.0
    powered = np.power(np.where(over, excess, 1.0), np.asarray(exponent, dtype=np.float64))
    return np.where(over, dt * powered / np.asarray(impulse, dtype=np.float64), 0.0)


def max_principal(S: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Largest eigenvalue of symmetric 3x3 tensors, for eq 23's spall criterion; local.

    Closed form (trigonometric solution of the characteristic cubic), about 2x faster than
    ``np.linalg.eigvalsh`` on 1e5 tensors. Its error is round-off times the deviator's size,
    rising to about sqrt(round-off) (1e-8 relative) where the two largest eigenvalues coincide
    (arccos is steep at -1): ample for a threshold test.

    Args:
        S: Tensors [any unit], (..., 3, 3); only the symmetric part is used.

    Returns:
        (...) largest eigenvalues, in the unit of S.
    """
    t = np.asarray(S, dtype=np.float64)
    sym = 0.5 * (t + np.swapaxes(t, -1, -2))
    q = np.trace(sym, axis1=-2, axis2=-1) / 3.0
    dev = sym - q[..., None, None] * np.eye(3)
    p = np.sqrt(np.einsum("...ij,...ij->...", dev, dev) / 6.0)
    safe = np.where(p > 0.0, p, 1.0)
    r = np.linalg.det(dev / safe[..., None, None]) / 2.0 if sym.size else np.zeros(q.shape)
    phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
    return np.where(p > 0.0, q + 2.0 * p * np.cos(phi), q)


#: Why an element failed, in :func:`failure_causes`' order of precedence: its mean
#: temperature reached the melting point (both damages set to 1), its normal damage D reached
#: 1 (eq 24: tension), or its deviatoric damage d did (eq 23: the principal stress past the
#: spall stress, or the plastic strain past the failure strain).
FAILURE_CAUSES = ("melting", "tensile_damage", "shear_damage")


def failure_causes(*, was_intact: npt.ArrayLike, melted: npt.ArrayLike, d: npt.ArrayLike,
                   D: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Each element's failure cause in one update: an index into FAILURE_CAUSES, or -1; local.

    Args:
        was_intact: The element carried force before the update.
        melted: Its mean temperature reached the melting point in the update.
        d: Its deviatoric damage after the update's increment [-].
        D: Its normal damage after the update's increment [-].

    An element that was intact and ends with d or D at 1 failed in this update; one that
    melted failed by melting whatever its damage, and one whose two damages reached 1
    together counts as tensile.
    """
    intact = np.asarray(was_intact, dtype=bool)
    hot = np.asarray(melted, dtype=bool)
    tensile = np.asarray(D, dtype=np.float64) >= 1.0
    shear = np.asarray(d, dtype=np.float64) >= 1.0
    cause = np.select([hot, tensile, shear], [0, 1, 2], default=-1).astype(np.int64)
    return np.where(intact, cause, -1)
