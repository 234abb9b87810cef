"""Compiled per-particle passes over the blocked state that every evaluation makes; local.

Each replaces a few numpy temporaries of the size of the state (measured on the bench
lattice: together about 10% of a particle-only right-hand side).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def displacement_extent(x, x_ref, out):
    """Extent of the displacements d_i = x_i - x_ref_i of two (n, 3) arrays, into out (7,).

    out[0] = max_i |d_i|^2 [cm2], out[1:4] = -min_i d_i and out[4:7] = max_i d_i per
    component [cm] (all to be reduced with MAX; an empty set gives 0 and -inf).
    """
    out[0] = 0.0
    for c in range(3):
        out[1 + c] = -np.inf
        out[4 + c] = -np.inf
    for i in range(x.shape[0]):
        s = 0.0
        for c in range(3):
            d = x[i, c] - x_ref[i, c]
            s += d * d
            if -d > out[1 + c]:
                out[1 + c] = -d
            if d > out[4 + c]:
                out[4 + c] = d
        if s > out[0]:
            out[0] = s


def relative_displacement_bound(extent):
    """An upper bound on max_ij |d_i - d_j| [cm] from :func:`displacement_extent`'s (7,).

    The smaller of twice the largest displacement and the diagonal of the displacements'
    bounding box: a body moving as a whole moves no pair apart, however far it went.
    """
    if not np.isfinite(extent[4]):
        return 0.0
    span = extent[4:7] + extent[1:4]
    return float(min(2.0 * np.sqrt(extent[0]), np.sqrt(np.dot(span, span))))


@numba.njit(cache=True)
def velocities(y, mass, v):
    """Velocities p / m of the blocked state (n, 7) into v (n, 3); returns max |v|^2 [cm2/us2]."""
    worst = 0.0
    for i in range(y.shape[0]):
        s = 0.0
        for c in range(3):
            vc = y[i, 3 + c] / mass[i]
            v[i, c] = vc
            s += vc * vc
        if s > worst:
            worst = s
    return worst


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
