"""Compiled per-particle passes over the blocked state that every evaluation makes; local.

Each replaces a few numpy temporaries of the size of the state (measured on the bench
lattice: together about 10% of a particle-only right-hand side).
"""

from __future__ import annotations

import numba


@numba.njit(cache=True)
def same_values(a, b):
    """Whether two (n, 3) arrays hold the same values (NaN equal to nothing); local.

    ``np.array_equal`` without its temporaries: it stops at the first difference.
    """
    if a.shape[0] != b.shape[0]:
        return False
    for i in range(a.shape[0]):
        for c in range(3):
            if a[i, c] != b[i, c]:
                return False
    return True


@numba.njit(cache=True)
def velocities(y, mass, v):
    """Velocities p / m of the blocked state (n, 7) into v (n, 3)."""
    for i in range(y.shape[0]):
        for c in range(3):
            v[i, c] = y[i, 3 + c] / mass[i]


@numba.njit(cache=True, parallel=True)
def kick(y, rates, duration, mass, v_mid):
    """y[:, 3:] += duration * rates[:, 3:] in place, and the kick's midpoint velocities.

    ``v_mid`` (n, 3) [cm/us] receives (p_before + p_after) / 2m, the velocities at which
    the kick's forces do exactly the kinetic-energy change it makes.
    """
    for i in numba.prange(y.shape[0]):
        for c in range(3):
            before = y[i, 3 + c]
            after = before + duration * rates[i, 3 + c]
            y[i, 3 + c] = after
            v_mid[i, c] = 0.5 * (before + after) / mass[i]
        for c in range(6, y.shape[1]):
            y[i, c] += duration * rates[i, c]


@numba.njit(cache=True, parallel=True)
def drift_and_predict(y, rates, dt, half, mass, predicted):
    """Drift y (c += dt p / m); ``predicted`` = y with p and X kicked by ``half`` * ``rates``.

    The prediction is the state the next evaluation sees: the drifted positions with the
    momenta and entropies of a further half kick with the old rates: ``half`` = dt / 2 for
    one global step; with step bins (:mod:`hybrid_fx.solvers.binned_verlet`) the rates are
    per finest step of the cycle and ``half`` is half that finest step [us].
    """
    for i in numba.prange(y.shape[0]):
        for c in range(3):
            y[i, c] += dt * y[i, 3 + c] / mass[i]
            predicted[i, c] = y[i, c]
        for c in range(3, y.shape[1]):
            predicted[i, c] = y[i, c] + half * rates[i, c]


@numba.njit(cache=True, parallel=True)
def add_force_change(r, new, old):
    """r[:, 3:6] += new - old for rates r (n, block) and forces new, old (n, 3); in place."""
    for i in numba.prange(r.shape[0]):
        for c in range(3):
            r[i, 3 + c] += new[i, c] - old[i, c]


@numba.njit(cache=True, parallel=True)
def pack_rates(v, force, diss, heat, mass, cv, theta, y, x_min, out, theta_s):
    """The rates (n, 7) of eq 31 from an evaluation's per-particle sums; in place.

    For the n = out.shape[0] owned rows: out[:, :3] = v, out[:, 3:6] = force and
    out[:, 6] = (diss - heat) / (m c_v theta_s), the entropy variable's rate, with the
    temperature per unit X theta_s = theta / max(X, x_min) (X = y[:, 6]), also written.
    """
    for i in numba.prange(out.shape[0]):
        for c in range(3):
            out[i, c] = v[i, c]
            out[i, 3 + c] = force[i, c]
        x = y[i, 6]
        if x < x_min:  # (a NaN stays NaN, as with np.maximum)
            x = x_min
        theta_s[i] = theta[i] / x
        out[i, 6] = (diss[i] - heat[i]) / (mass[i] * cv[i] * theta_s[i])
