"""The viscosity (eq 27) as a limited pair relaxation within each kick: no step bound; local.

An explicit viscous force -k_ij (v_i - v_j) bounds the step by the viscous rate
D_i = sum_j k_ij / m_i (:mod:`hybrid_fx.step_bounds`). Applied instead as impulses within a
kick of duration tau, at the velocities v the kick's forces left,

    J_ij = -tau k~_ij (v_i - v_j),   k~_ij = k_ij min(1, 1 / (2 tau max(D_i, D_j))),

(J_ij on i, -J_ij on j), the relaxation has no bound at all:

* momentum: the impulses of a pair are equal and opposite;
* stability: tau D~_i = tau sum_j k~_ij / m_i <= min(tau D_i, 1/2), so tau M^-1 C~ (C~ the
  graph Laplacian of k~) has its eigenvalues in [0, 1] by Gershgorin (row i at most
  2 tau D~_i), and every mode decays monotonically, whatever the step: no pair's relative
  velocity is overshot, however stiff the viscosity;
* energy: the kinetic energy the impulses remove, sum_pairs tau k~ |v_ij|^2 -
  sum_i |J_i|^2 / (2 m_i) (J_i the sum on i), is credited as heat, half of each pair's term
  to each particle and each particle's own |J_i|^2 / (2 m_i) taken from it, exactly;
* heat >= 0 per particle: by Cauchy-Schwarz |J_i|^2 / (2 m_i) <= tau D~_i times the
  particle's pair heat, and tau D~_i <= 1/2. That bound needs the halves: the rates share a
  pair's heat by mass instead (:func:`hybrid_fx.particles.kernels.pair_forces`), under
  which a light particle's share can fall below its own |J_i|^2 / (2 m_i).

Where 2 tau D <= 1 (both particles) the impulse is exactly the explicit viscous force times
tau: a kick-drift-kick step within the explicit viscous bound (dt D <= 0.3 at the default
safety) sees the viscosity unchanged. Where the viscosity is stiffer, a pair's impulse is
capped at what relaxes its stiffest particle by half, which is all a step longer than the
viscous time can resolve anyway.
"""

from __future__ import annotations

import numba
import numpy as np

from hybrid_fx.threads import chunk, threads_for

#: Pairs per thread below which the relaxation runs on one thread.
MIN_PAIRS_PER_THREAD = 20_000


@numba.njit(cache=True, error_model="numpy")
def _relax_range(lo, hi, pi, pj, coef, damping, duration, v, impulse, heat):
    """The pairs [lo, hi) of :func:`relaxation_impulses`, before the self terms; local."""
    for p in range(lo, hi):
        k = coef[p]
        if k == 0.0:
            continue
        i, j = pi[p], pj[p]
        d = damping[i] if damping[i] > damping[j] else damping[j]
        stiff = 2.0 * duration * d
        kt = duration * k if stiff <= 1.0 else duration * k / stiff
        w2 = 0.0
        for c in range(3):
            dv = v[i, c] - v[j, c]
            impulse[i, c] -= kt * dv
            impulse[j, c] += kt * dv
            w2 += dv * dv
        e = 0.5 * kt * w2
        heat[i] += e
        heat[j] += e


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _relax_threads(nt, pi, pj, coef, damping, duration, v, impulse, heat):
    m = pi.shape[0]
    n = heat.shape[0]
    ibuf = np.empty((nt, n, 3))
    hbuf = np.empty((nt, n))
    for t in numba.prange(nt):
        ibuf[t] = 0.0
        hbuf[t] = 0.0
        lo, hi = chunk(m, t, nt)
        _relax_range(lo, hi, pi, pj, coef, damping, duration, v, ibuf[t], hbuf[t])
    for i in numba.prange(n):
        for t in range(nt):
            for c in range(3):
                impulse[i, c] += ibuf[t, i, c]
            heat[i] += hbuf[t, i]


@numba.njit(cache=True, error_model="numpy")
def _self_terms(impulse, mass, heat):
    """heat_i -= |J_i|^2 / (2 m_i) for the owned rows (mass.shape[0]); local."""
    for i in range(mass.shape[0]):
        s = impulse[i, 0] ** 2 + impulse[i, 1] ** 2 + impulse[i, 2] ** 2
        heat[i] -= 0.5 * s / mass[i]


def relaxation_impulses(pi, pj, coef, damping, duration, v, mass, impulse, heat):
    """Viscous impulses of one kick and the heat they make; local.

    Args (arrays of owned + halo particles unless noted):
        pi, pj: Pair list.
        coef: Viscous coefficient k_ij of each pair [g/us] (0: not viscous), from the
            evaluation (:func:`hybrid_fx.particles.kernels.pair_forces`).
        damping: Viscous rate D_i = sum_j k_ij / m_i of each particle [1/us], complete on
            the halo rows too (from their owners).
        duration: The kick's duration tau [us].
        v: Velocities the kick's forces left [cm/us], (n, 3).
        mass: Owned particles' masses [g]; their number sets which rows are complete.
        impulse: (n, 3) zeros in; receives each particle's viscous impulse [g cm/us].
        heat: (n,) zeros in; receives each particle's viscous heat [Mbar cm3], >= 0 and
            equal in sum to the kinetic energy the impulses remove (owned rows).
    """
    m = pi.shape[0]
    nt = threads_for(m, MIN_PAIRS_PER_THREAD)
    if nt == 1:
        _relax_range(0, m, pi, pj, coef, damping, duration, v, impulse, heat)
    else:
        _relax_threads(nt, pi, pj, coef, damping, duration, v, impulse, heat)
    _self_terms(impulse, mass, heat)
