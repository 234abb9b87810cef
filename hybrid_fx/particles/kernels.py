"""Particle physics over a pair list: kernel density (eqs 1-5), forces, viscosity, conduction.

All functions are local, compiled and never raise; they read plain arrays and accumulate into
arrays sized for owned + halo particles (halo rows come out incomplete and are ignored).
The pair passes use numba's threads: each thread sums its share of the pairs into sums of
its own, which are then added (pairs scatter to both particles, so threads may not share
one sum); the result differs from one thread's by round-off only.

Density (eqs 1, 2, 4, 5 as read in DESIGN.md section 5):

    rho_i = rho0_i + (1/nhat_i) sum_ref rho0_j [(r0_ij/r_ij)^3 - 1] L(r0_ij - r_ij)
                   + sum_other rho0_j beta [1 - r_ij/(2 h_j)] L(2 h_j - r_ij),  beta = 1/(2 alpha^3)

Forces are the exact gradient of U0 = sum_i m_i u_i(rho_i, s_i): with A_i = m_i P_i / rho_i^2,
each pair contributes dU0/dr = A_i drho_i/dr + A_j drho_j/dr along the line of centres.

Viscosity (eq 27) acts on approaching interacting pairs, f_i = -(C0 + C1 |v_ij|) v_ij with
C0 = c_l m c / h and C1 = c_q m / h (pair means; eq 5's pairs, where bodies meet, have a
c_l of their own); its dissipation (C0 + C1|v_ij|) |v_ij|^2 >= 0
is shared by mass, m_i / (m_i + m_j) to i, so that both particles warm alike per gram (in
place of eq 29's f_i . v_i; DESIGN.md section 5 says half to each, which overheated light
surface corners, docs/method.md).
Conduction (eq 30) on the same pairs: R_ij = c_k m c_v |v_ij| / h (Noh-type heat flux).
"""

from __future__ import annotations

import numba
import numpy as np

from hybrid_fx.threads import chunk, threads_for

#: A reference pair counts as compressed below r0 (1 - REST_TOLERANCE): the rest distances are
#: computed by other floating-point operations than r, and a last-bit difference must not
#: make rho differ from rho0 at rest. Eq 4's term starts at 3 REST_TOLERANCE there, a jump a
#: bond that sits at its rest length (a relaxing surface keeps many near it) turns into a
#: density difference between two rank counts: 1e-12 made that 4e-13 and 1 and 2 ranks then
#: parted to 1.3e-9 of the span in 100 steps of the demo; 1e-14 (45 ulps) keeps it round-off.
REST_TOLERANCE = 1e-14


#: Weight K of a neighbour's approach speed w in the wave bound l / (c + K w): at a closing
#: speed well above the sound speed a step may close at most CFL / K of a spacing. The
#: contact kernel (eq 5) stiffens over that distance and its force starts with a jump at
#: first touch, so a run's energy error gathers at its impacts (with weight 1, first
#: contact at 20 km/s reversed pairs within one kick: docs/stability.md). 3 rather than 2
#: (2026-12-22): ISCL case 1 at resolution 1 took 6% more steps for a 20% smaller energy
#: error, the default demo 0.4% more for 6% smaller (docs/performance.md).
CLOSING_WEIGHT = 3.0

#: Pairs per thread below which a pair kernel runs on one thread (the per-thread sums and
#: their reduction cost more than they save).
MIN_PAIRS_PER_THREAD = 20_000


@numba.njit(cache=True, error_model="numpy", inline="always")
def _offset(x, i, j):
    """x_i - x_j and its squared length; local."""
    dx = x[i, 0] - x[j, 0]
    dy = x[i, 1] - x[j, 1]
    dz = x[i, 2] - x[j, 2]
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


@numba.njit(cache=True, error_model="numpy", inline="always")
def add_by_mass(heat, i, j, mass, e):
    """Add a pair's heat ``e`` to particles i and j by mass: m_i / (m_i + m_j) to i.

    Both particles then warm alike per gram; halves put up to 8x the heat per gram into a
    body's light surface corners (down to 1/16 of a cell's mass) and made them the hottest
    1% of a contact (docs/method.md, "A pair's heat by mass"). Each share is taken from its
    own mass, not as 1 minus the other's, so a pair listed (j, i) on another rank gives both
    particles the same bits.
    """
    per_gram = e / (mass[i] + mass[j])
    heat[i] += mass[i] * per_gram
    heat[j] += mass[j] * per_gram


@numba.njit(cache=True, error_model="numpy", inline="always")
def contact_shape(q, stiffening):
    """Eq 5's kernel g(q) at q = r / 2h and dg/dq, stiffened by gamma = ``stiffening``.

    g(q) = (1 - q) + gamma (1/q - 1)^2 / 2: the report's linear kernel (gamma = 0) plus a
    term that starts with zero slope at first touch (q = 1) and grows without bound as the
    pair closes, so that the contact force rises with the overlap as the reference bonds'
    do (docs/method.md, "A contact that holds").
    """
    t = 1.0 / q - 1.0
    return (1.0 - q) + 0.5 * stiffening * t * t, -1.0 - stiffening * t / (q * q)


@numba.njit(cache=True, error_model="numpy")
def _density_range(lo, hi, pi, pj, r0, x, rho0, h, nhat, beta, stiffening, rho,
                   rho_contact):
    """:func:`kernel_density` over the pairs [lo, hi); local."""
    for p in range(lo, hi):
        i, j = pi[p], pj[p]
        r = np.sqrt(_offset(x, i, j)[3])
        if r0[p] > 0.0:
            if r < r0[p] * (1.0 - REST_TOLERANCE):
                q = r0[p] / r
                w = q * q * q - 1.0
                rho[i] += rho0[j] * w / nhat[i]
                rho[j] += rho0[i] * w / nhat[j]
        elif r0[p] == 0.0:
            if r < 2.0 * h[j]:
                g, _ = contact_shape(r / (2.0 * h[j]), stiffening)
                rho_contact[i] += rho0[j] * beta * g
            if r < 2.0 * h[i]:
                g, _ = contact_shape(r / (2.0 * h[i]), stiffening)
                rho_contact[j] += rho0[i] * beta * g


def kernel_density(pi, pj, r0, x, rho0, h, nhat, beta, rho, rho_contact, *,
                   stiffening=0.0):
    """Add the eq 4 sums to ``rho`` (pre-filled with rho0), eq 5's to ``rho_contact``; local.

    Pairs with r0 > 0 are reference pairs (eq 4), r0 == 0 contact pairs (eq 5); r0 < 0 marks
    a bonded pair that takes neither (:mod:`hybrid_fx.particles.deformation`).

    The two are kept apart so that the eq 4 reference density can be replaced
    (:mod:`hybrid_fx.particles.deformation`); the density is their sum.
    """
    m = pi.shape[0]
    nt = threads_for(m, MIN_PAIRS_PER_THREAD)
    if nt == 1:
        _density_range(0, m, pi, pj, r0, x, rho0, h, nhat, beta, stiffening, rho,
                       rho_contact)
    else:
        _density_threads(nt, pi, pj, r0, x, rho0, h, nhat, beta, stiffening, rho,
                         rho_contact)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _density_threads(nt, pi, pj, r0, x, rho0, h, nhat, beta, stiffening, rho, rho_contact):
    m = pi.shape[0]
    n = rho.shape[0]
    buf = np.empty((nt, 2, n))  # one set of sums per thread: pairs scatter to i and j
    for t in numba.prange(nt):
        buf[t] = 0.0  # each thread zeroes (and first touches) its own sums
        lo, hi = chunk(m, t, nt)
        _density_range(lo, hi, pi, pj, r0, x, rho0, h, nhat, beta, stiffening, buf[t, 0],
                       buf[t, 1])
    for i in numba.prange(n):
        for t in range(nt):
            rho[i] += buf[t, 0, i]
            rho_contact[i] += buf[t, 1, i]


@numba.njit(cache=True, error_model="numpy")
def _forces_range(lo, hi, pi, pj, r0, x, v, rho0, h, nhat, beta, stiffening, a, a_ref, mass,
                  c, theta, cv, visc_linear, visc_linear_contact, visc_quadratic, conduction, reach,
                  visc_force, level, pass_level, force, dissipation, heat, closing, damping,
                  visc_coef, touching):
    """:func:`pair_forces` over the pairs [lo, hi); local."""
    for p in range(lo, hi):
        i, j = pi[p], pj[p]
        own_i = own_j = 1.0
        pair_term = True
        if pass_level >= 0:
            # The pass takes the terms of its bin: particle i's (its density's gradient),
            # particle j's, and the pair's own (viscosity, conduction) at the finer end's.
            li, lj = level[i], level[j]
            if li != pass_level and lj != pass_level:
                continue
            own_i = 1.0 if li == pass_level else 0.0
            own_j = 1.0 if lj == pass_level else 0.0
            pair_term = min(li, lj) == pass_level
        if pair_term:
            visc_coef[p] = 0.0
        ex, ey, ez, r2 = _offset(x, i, j)
        # In the lists' skin (half the pairs): no force, and no approach that counts
        # (below); decided before the square root, sqrt(fl(reach^2)) being reach exactly.
        rr = max(reach[i], reach[j])
        if r2 >= rr * rr:
            continue
        if r2 == 0.0:
            continue  # coincident particles: no line of centres, the pair force vanishes
        r = np.sqrt(r2)
        if r >= rr:
            continue
        active = False
        dudr = 0.0
        if r0[p] > 0.0:
            if r < r0[p] * (1.0 - REST_TOLERANCE):
                active = True
                q = r0[p] / r
                dw = -3.0 * q * q * q / r
                dudr = (own_i * a_ref[i] * rho0[j] / nhat[i]
                        + own_j * a_ref[j] * rho0[i] / nhat[j]) * dw
        elif r0[p] == 0.0:
            if r < 2.0 * h[j]:
                active = True
                _, dg = contact_shape(r / (2.0 * h[j]), stiffening)
                dudr += own_i * a[i] * rho0[j] * beta * (dg / (2.0 * h[j]))
            if r < 2.0 * h[i]:
                active = True
                _, dg = contact_shape(r / (2.0 * h[i]), stiffening)
                dudr += own_j * a[j] * rho0[i] * beta * (dg / (2.0 * h[i]))
        wx = v[i, 0] - v[j, 0]
        wy = v[i, 1] - v[j, 1]
        wz = v[i, 2] - v[j, 2]
        approach = (wx * ex + wy * ey + wz * ez) / r
        if approach < 0.0:
            # Pairs within the reach count, touching or not, so that the step before first
            # contact is already short enough not to jump bodies into each other; not the
            # listed pairs beyond it, which depend on when the lists were built (a run
            # restarted from a checkpoint must take the unbroken run's steps).
            if -approach > closing[i]:
                closing[i] = -approach
            if -approach > closing[j]:
                closing[j] = -approach
        if not active:
            continue
        touching[i] = 1.0
        touching[j] = 1.0
        ex /= r
        ey /= r
        ez /= r
        fx = -dudr * ex
        fy = -dudr * ey
        fz = -dudr * ez
        if approach < 0.0 and pair_term:
            speed = np.sqrt(wx * wx + wy * wy + wz * wz)
            mbar = 2.0 * mass[i] * mass[j] / (mass[i] + mass[j])
            hbar = 0.5 * (h[i] + h[j])
            cbar = 0.5 * (c[i] + c[j])
            # eq 5's pairs (where bodies meet) may have a linear damping of their own.
            linear = visc_linear_contact if r0[p] == 0.0 else visc_linear
            coef = mbar / hbar * (linear * cbar + visc_quadratic * speed)
            visc_coef[p] = coef
            damping[i] += coef / mass[i]
            damping[j] += coef / mass[j]
            fx -= visc_force * coef * wx
            fy -= visc_force * coef * wy
            fz -= visc_force * coef * wz
            add_by_mass(dissipation, i, j, mass, coef * speed * speed)
            if conduction > 0.0:
                rij = conduction * mbar * 0.5 * (cv[i] + cv[j]) * speed / hbar
                qij = rij * (theta[i] - theta[j])
                heat[i] += qij
                heat[j] -= qij
        force[i, 0] += fx
        force[i, 1] += fy
        force[i, 2] += fz
        force[j, 0] -= fx
        force[j, 1] -= fy
        force[j, 2] -= fz


def pair_forces(pi, pj, r0, x, v, rho0, h, nhat, beta, a, a_ref, mass, c, theta, cv,
                visc_linear, visc_quadratic, conduction, reach, force, dissipation, heat,
                closing, damping, visc_coef, touching, *, viscous_force=True,
                stiffening=0.0, level=None, pass_level=0, visc_linear_contact=None):
    """Conservative, viscous and conduction terms of every pair; local.

    Args (arrays of owned + halo particles unless noted):
        pi, pj, r0: Pair list and reference rest distances (0: a contact pair, eq 5;
            negative: a bonded pair with neither term, see :mod:`.deformation`).
        x, v: Positions [cm] and velocities [cm/us], (n, 3).
        rho0, h, nhat: Reference density, radius, reference-neighbour count.
        beta: 1/(2 alpha^3) of eq 5.
        a: m P / rho^2 [Mbar cm3 * cm3/g].
        a_ref: The same for the eq 4 reference terms: a, or 0 where the deformation-gradient
            density replaces eq 4 (:mod:`hybrid_fx.particles.deformation`).
        mass, c, theta, cv: Mass [g], sound speed [cm/us], temperature [kK], c_v.
        visc_linear, visc_quadratic, conduction: Dimensionless coefficients (``visc_linear``
            the linear viscosity's of every pair but eq 5's).
        reach: (n,) each particle's interaction reach [cm]; a pair closer than the larger
            of its two counts for ``closing``: within it every pair is listed whenever the
            lists were built.
        force: (n, 3) accumulates -dU0/dc plus viscous forces [g cm/us^2].
        dissipation: (n,) accumulates viscous dissipation rate [Mbar cm3/us], each pair's
            shared by mass (m_i / (m_i + m_j) to i): equal heating per gram.
        heat: (n,) accumulates conducted heat leaving the particle [Mbar cm3/us].
        closing: (n,) max approach speed over the neighbours within reach [cm/us].
        damping: (n,) accumulates the viscous rate sum_j coef_ij / m_i [1/us]; an explicit
            step must stay below its inverse.
        visc_coef: (pairs,) receives each pair's viscous coefficient coef_ij [g/us], 0
            where the pair is not viscous, for :func:`viscous_work` (written, not added).
        touching: (n,) zeros in; set to 1 for each particle with a pair that carries a
            force (a compressed reference pair, or a contact pair within eq 5's support):
            only such a particle's sound speed bounds its step
            (:func:`particle_step_bounds`).
        viscous_force: Add the viscous forces to ``force`` (False: the kicks apply the
            viscosity themselves, :mod:`.viscous_relaxation`; the coefficients, damping and
            dissipation are still computed).
        stiffening: gamma of eq 5's stiffened kernel [-] (:func:`contact_shape`; 0: eq 5
            as printed).
        level: (n,) each particle's step bin (:mod:`hybrid_fx.step_bins`), or None: every
            particle in bin 0. With it the call takes only the terms of bin ``pass_level``:
            particle i's pressure term where i is in that bin, and a pair's viscosity,
            conduction and ``damping`` where the finer of its two particles is; the
            other pairs are skipped and their ``visc_coef`` left as it was.
        pass_level: The bin whose terms this call takes.
        visc_linear_contact: The linear viscosity's coefficient of eq 5's pairs (r0 == 0, where
            bodies and debris meet) [-]; None: ``visc_linear``.
    """
    vf = 1.0 if viscous_force else 0.0
    m = pi.shape[0]
    if visc_linear_contact is None:
        visc_linear_contact = visc_linear
    if level is None:
        level, pass_level = NO_BINS, -1  # every term, no bin to read
    nt = threads_for(m, MIN_PAIRS_PER_THREAD)
    if nt == 1:
        _forces_range(0, m, pi, pj, r0, x, v, rho0, h, nhat, beta, stiffening, a, a_ref, mass,
                      c, theta, cv, visc_linear, visc_linear_contact, visc_quadratic, conduction,
                      reach, vf, level, pass_level, force, dissipation, heat, closing, damping,
                      visc_coef, touching)
    else:
        _forces_threads(nt, pi, pj, r0, x, v, rho0, h, nhat, beta, stiffening, a, a_ref, mass,
                        c, theta, cv, visc_linear, visc_linear_contact, visc_quadratic, conduction,
                        reach, vf, level, pass_level, force, dissipation, heat, closing,
                        damping, visc_coef, touching)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _forces_threads(nt, pi, pj, r0, x, v, rho0, h, nhat, beta, stiffening, a, a_ref, mass, c,
                    theta, cv, visc_linear, visc_linear_contact, visc_quadratic, conduction, reach,
                    visc_force, level, pass_level, force, dissipation, heat, closing, damping,
                    visc_coef, touching):
    m = pi.shape[0]
    n = force.shape[0]
    fbuf = np.empty((nt, n, 3))
    sbuf = np.empty((nt, 5, n))  # dissipation, heat, closing, damping, touching
    for t in numba.prange(nt):
        fbuf[t] = 0.0
        sbuf[t] = 0.0
        lo, hi = chunk(m, t, nt)
        _forces_range(lo, hi, pi, pj, r0, x, v, rho0, h, nhat, beta, stiffening, a, a_ref, mass,
                      c, theta, cv, visc_linear, visc_linear_contact, visc_quadratic, conduction,
                      reach, visc_force, level, pass_level, fbuf[t], sbuf[t, 0], sbuf[t, 1],
                      sbuf[t, 2], sbuf[t, 3], visc_coef, sbuf[t, 4])
    for i in numba.prange(n):
        for t in range(nt):
            for d in range(3):
                force[i, d] += fbuf[t, i, d]
            dissipation[i] += sbuf[t, 0, i]
            heat[i] += sbuf[t, 1, i]
            if sbuf[t, 2, i] > closing[i]:
                closing[i] = sbuf[t, 2, i]
            damping[i] += sbuf[t, 3, i]
            if sbuf[t, 4, i] > touching[i]:
                touching[i] = sbuf[t, 4, i]


#: The ``level`` of a pass over every term (with ``pass_level`` -1: no bin is read).
NO_BINS = np.zeros(0, dtype=np.int64)


@numba.njit(cache=True, error_model="numpy")
def pair_damping(pi, pj, visc_coef, mass, damping):
    """Damping += each pair's viscous rate coef_ij / m on both its particles; local.

    One pass in list order (as :func:`pair_forces` adds them on one thread), so that the
    sums do not depend on how the pairs were split into passes (step bins).
    """
    for p in range(pi.shape[0]):
        k = visc_coef[p]
        if k != 0.0:
            i, j = pi[p], pj[p]
            damping[i] += k / mass[i]
            damping[j] += k / mass[j]


@numba.njit(cache=True, error_model="numpy")
def _work_range(lo, hi, pi, pj, visc_coef, v_force, v_mid, mass, power):
    """:func:`viscous_work` over the pairs [lo, hi); local."""
    for p in range(lo, hi):
        k = visc_coef[p]
        if k == 0.0:
            continue
        i, j = pi[p], pj[p]
        w = 0.0
        for d in range(3):
            w += (v_force[i, d] - v_force[j, d]) * (v_mid[i, d] - v_mid[j, d])
        if w <= 0.0:
            continue  # the pair's relative velocity turned within the kick: no heat, never cold
        add_by_mass(power, i, j, mass, k * w)  # as pair_forces shares its dissipation


def viscous_work(pi, pj, visc_coef, v_force, v_mid, mass, power):
    """Rate of kinetic energy the viscous forces remove at the velocities v_mid; local.

    The viscous force of pair p, -coef_p (v_i - v_j) with the velocities ``v_force`` it was
    evaluated at, does work -coef_p (v_i - v_j) . (u_i - u_j) on velocities u = ``v_mid``.
    A kick's midpoint velocities make that the kick's exact kinetic-energy change (KE is
    (p_before + p_after) / 2m . dp), so crediting it to the entropy keeps the energy exact.
    Each pair's work goes to its particles' ``power`` (n,) [Mbar cm3/us] by mass, as the
    dissipation of :func:`pair_forces` (``mass``: local masses [g], (n,)). A pair
    whose relative velocity turned within the kick (work < 0: a step too long for the
    contact) is credited nothing rather than cooled: dissipation stays >= 0 per pair, and
    the energy error then shows the overshoot.
    """
    m = pi.shape[0]
    nt = threads_for(m, MIN_PAIRS_PER_THREAD)
    if nt == 1:
        _work_range(0, m, pi, pj, visc_coef, v_force, v_mid, mass, power)
    else:
        _work_threads(nt, pi, pj, visc_coef, v_force, v_mid, mass, power)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _work_threads(nt, pi, pj, visc_coef, v_force, v_mid, mass, power):
    m = pi.shape[0]
    n = power.shape[0]
    buf = np.empty((nt, n))
    for t in numba.prange(nt):
        buf[t] = 0.0
        lo, hi = chunk(m, t, nt)
        _work_range(lo, hi, pi, pj, visc_coef, v_force, v_mid, mass, buf[t])
    for i in numba.prange(n):
        for t in range(nt):
            power[i] += buf[t, i]


@numba.njit(cache=True, error_model="numpy", parallel=True)
def particle_step_bounds(h, rho0, rho, c, closing, damping, touching, wave, rate):
    """Each owned particle's wave and viscous-rate step bounds [us]; local.

    Fills ``wave`` and ``rate`` (one per owned particle, their length sets how many):
    wave_i = l_i / (c_i + K w_i) (K = :data:`CLOSING_WEIGHT`), with the compressed spacing
    l_i = h_i (rho0_i/rho_i)^(1/3), the sound speed c_i and the fastest approach w_i of a
    listed neighbour; the sound speed counts only where ``touching_i`` > 0 (the particle
    has a pair carrying a force or an intact element: a free particle carries no wave,
    whatever its temperature, and only its approach to others bounds its step); and
    rate_i = 1 / (2 damping_i), row i of the Gershgorin bound on the inverse of the
    viscosity's largest rate (:mod:`hybrid_fx.step_bounds`). Either is inf where nothing
    bounds it. Their minima are the global step's bounds; per particle they are what step
    bins would be assigned from.
    """
    for i in numba.prange(wave.shape[0]):
        ell = h[i] * (rho0[i] / rho[i]) ** (1.0 / 3.0)
        ceff = (c[i] if touching[i] > 0.0 else 0.0) + CLOSING_WEIGHT * closing[i]
        wave[i] = ell / ceff if ceff > 0.0 else np.inf
        rate[i] = 1.0 / (2.0 * damping[i]) if damping[i] > 0.0 else np.inf
