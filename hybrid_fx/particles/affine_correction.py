"""Eq 4 corrected to be exact under every affine deformation (``density = "affine_corrected"``).

For a particle i with a usable stencil (:mod:`.deformation`: neighbours on all sides, all
reference bonds in the pair list) and its least-squares deformation gradient F_i,

    rho_ref,i = eq4_i(x) + w_i (max(rho0_i / det F_i, rho0_i) - eq4_i(F_i D)),

where eq4_i(x) is the report's kernel density on the current bonds, eq4_i(F_i D) the same
kernel read on the affinely deformed reference stencil (bond lengths |F_i D_ij|), and w_i the
stretch fade of :mod:`.deformation`. Why each part:

* Under an affine deformation the current bonds are F D, the two eq 4 terms cancel to
  round-off and rho_ref = rho0 / det F exactly (uniaxial, uniform, shear) where eq 4 alone
  reads rho0 (3 / (2 + lambda^2))^(3/2) under uniaxial strain and too much under shear.
* Non-affine motion keeps eq 4's stiffness: the centre sublattice shifted against the corner
  sublattice changes no F (sum_j D_ij = 0 inside), but it changes eq 4(x). The max form of
  :mod:`.deformation` switched eq 4's bond terms off where rho_F won, and that shift became a
  zero-energy mode (the uniaxial elastic wave ran 3.1% slow, docs/method.md).
* ``max(rho_F, rho0)``: the particle terms carry compression only, as eq 4 does (tension is
  the pyramids'), so an affine stretch gives rho0, not less.
* No max between two densities, so nothing flips with round-off.
* The stencil's translation t_i (its bonds' mean misfit: the sublattice shift) is left out
  of the non-affinity fade and adds kappa rho0 eta_t, eta_t = n |t_i|^2 / tr A
  (:data:`SUBLATTICE_STIFFNESS`, :func:`_correction`): under strong compression eq 4
  alone softens against that shift.

Faces, edges, corners and inverted or broken stencils keep eq 4 alone.

Gradient. With a_i = m_i P_i / rho_i^2 and K_i(F) = sum_j rho0_j W(|F D_ij| / r0_ij) / nhat_i
(W(s) = s^-3 - 1 for s < 1 - REST_TOLERANCE, as eq 4), the correction's excess
e_i = max(rho_F - rho0, 0) - K_i has dE/dF = -rho_F F^-T [rho_F > rho0] - dK/dF, so
:func:`hybrid_fx.particles.deformation.bond_forces` applies it with
G_i = a_i w_i (rho_F F^-T [rho_F > rho0] + dK_i/dF) A_i^-1 and q_i = a_i w_i e_i, on top of
eq 4's own pair forces (which stay on: a_ref = a).

All functions are local, compiled and never raise.
"""

from __future__ import annotations

import numba
import numpy as np

from hybrid_fx.particles.deformation import bond_sum, stencil_gradient
from hybrid_fx.particles.kernels import REST_TOLERANCE

#: Non-affinity eta_i = sum_j |d_ij - F_i D_ij|^2 / sum_j |D_ij|^2 where the correction starts
#: to fade, and where it is gone: a stencil that F no longer describes (crushed, torn debris)
#: keeps eq 4 alone, whose reading of its bonds is then the better one.
#: (One bond of a BCC stencil crushed to 0.42 r0 reads 0.026, one at 0.8 r0 0.003; an
#: affine map reads 0 to round-off. docs/method.md has the shot that set these.)
NONAFFINE_FADE = (0.005, 0.02)

#: Compression rho_F / rho0 = 1 / det F where the correction starts to fade, and where it is
#: gone. Aluminium's Hugoniot (the EOS's own) reads 2.8 at a 70 km/s symmetric impact, the
#: fastest scene; a stencil that F reads beyond 3 is flattened, not compressed: a sheet
#: stretched in its plane and collapsed across it (det F -> 0 with every bond F D still
#: long, so eq 4 reads nothing), where rho_F F^-T grows as 1 / det F^2. One such stencil
#: at the edge of a 10 km/s planar impact read rho_F = 2,800 rho0 and blew the run up
#: (docs/method.md).
CRUSH_FADE = (3.0, 4.5)

#: kappa: the density a stencil's translation against its neighbours adds, per unit of its
#: share of the misfit eta_t = n |t|^2 / tr A, in rho0 [-]. The translation is the centre
#: sublattice's shift against the corners, which no F sees. Eq 4 alone resists it at small
#: compression but not under strong uniaxial compression, where the bonds lie nearly across
#: the shift and their lengths fall with it: on a BCC stencil compressed along z by
#: lambda = 0.6, 0.5, 0.4, 0.33 (rho0 / lambda up to the compression fade), eq 4's density
#: falls by 0.65, 1.37, 2.15, 2.69 rho0 eta_t (the shift as far as 0.2 of a cell), so the
#: shocked lattice of a 10-20 km/s impact buckled into it (docs/method.md). 4 keeps the mode
#: stiff up to the compression fade; it is 0 under every affine map, so exactness is kept.
SUBLATTICE_STIFFNESS = 4.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def _zero_matrix(m, i):
    """m[i] = 0 for a (n, 3, 3) array, in place."""
    for r in range(3):
        for c in range(3):
            m[i, r, c] = 0.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def _affine_gradient(i, b, a_inv, usable, count, nhat, w, rho0, f, f_inv_t, rho_f, active):
    """F_i = B_i A_i^-1, F_i^-T and rho0 / det F_i of particle i, if its correction counts.

    Args:
        i: The particle.
        b: (n, 3, 3) B_i = sum_j d_ij D_ij^T [cm2].
        a_inv: (n, 3, 3) A_i^-1 [1/cm2].
        usable: Particles whose stencil may be used (a rest property).
        count: Reference bonds found in the pair list now.
        nhat: Reference bonds expected.
        w: Stretch weights prod_j phi(r_ij / r0_ij) [-].
        rho0: Reference density [g/cm3].
        f: Out, (n, 3, 3) F_i where active (other rows undefined).
        f_inv_t: Out, (n, 3, 3) F_i^-T where active (other rows undefined).
        rho_f: Out, rho0 / det F_i where active, else 0 [g/cm3].
        active: Out, whether the correction counts: usable, every bond present, w > 0 and
            det F > 0 (an inverted stencil keeps eq 4 alone).
    """
    rho_f[i] = 0.0
    active[i] = False
    if not usable[i] or count[i] != nhat[i] or w[i] <= 0.0:
        return
    det = stencil_gradient(b, a_inv, i, f[i], f_inv_t[i])
    if det <= 0.0:
        return
    active[i] = True
    rho_f[i] = rho0[i] / det


@numba.njit(cache=True, error_model="numpy", inline="always")
def _affine_bond(f, i, d0, d1, d2, r0, scale, k, dk_df):
    """Add bond D = (d0, d1, d2) of particle i read through F_i to K_i and dK_i/dF."""
    e0 = f[i, 0, 0] * d0 + f[i, 0, 1] * d1 + f[i, 0, 2] * d2
    e1 = f[i, 1, 0] * d0 + f[i, 1, 1] * d1 + f[i, 1, 2] * d2
    e2 = f[i, 2, 0] * d0 + f[i, 2, 1] * d1 + f[i, 2, 2] * d2
    length = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if length >= r0 * (1.0 - REST_TOLERANCE) or length == 0.0:
        return
    q = r0 / length
    k[i] += scale * (q * q * q - 1.0)
    # dW/dF = W'(s) (F D) D^T / (|F D| r0), W'(s) = -3 s^-4 = -3 q^4.
    c = -3.0 * scale * q * q * q * q / (length * r0)
    dk_df[i, 0, 0] += c * e0 * d0
    dk_df[i, 0, 1] += c * e0 * d1
    dk_df[i, 0, 2] += c * e0 * d2
    dk_df[i, 1, 0] += c * e1 * d0
    dk_df[i, 1, 1] += c * e1 * d1
    dk_df[i, 1, 2] += c * e1 * d2
    dk_df[i, 2, 0] += c * e2 * d0
    dk_df[i, 2, 1] += c * e2 * d1
    dk_df[i, 2, 2] += c * e2 * d2


@numba.njit(cache=True, error_model="numpy", inline="always")
def _smooth_fade(x, start, end):
    """(psi, dpsi/dx): 1 up to start, a C1 smoothstep to 0 at end (both fades)."""
    if x <= start:
        return 1.0, 0.0
    if x >= end:
        return 0.0, 0.0
    width = end - start
    t = (x - start) / width
    return 1.0 - t * t * (3.0 - 2.0 * t), -6.0 * t * (1.0 - t) / width


@numba.njit(cache=True, error_model="numpy", inline="always")
def _kernel_sum(i, start, other, rest, x, x0, f, active, rho0, nhat, k, dk_df, resid,
                misfit_sum, bond_sum_0):
    """K_i = eq4_i(F_i D) - rho0_i, dK_i/dF and the fit's residual of particle i.

    The per-particle arrays (f, active, nhat, k, dk_df, resid, misfit_sum, bond_sum_0) hold
    the owned particles only (their length n), as the bonds do; bond ends at n or beyond are
    halo particles.

    Args:
        i: The particle.
        start: Where each owned particle's reference bonds begin (n + 1,)
            (:class:`hybrid_fx.particles.deformation.Bonds`).
        other: Each bond's other end.
        rest: Each bond's rest length [cm].
        x: Current positions of the owned and halo particles [cm].
        x0: Reference positions of the owned and halo particles [cm].
        f: (n, 3, 3) F_i (read where active).
        active: Particles whose correction counts (:func:`_affine_gradient`).
        rho0: Reference density of the owned and halo particles [g/cm3].
        nhat: Reference bonds expected.
        k: Out, (n,) K_i (0 where not active) [g/cm3].
        dk_df: Out, (n, 3, 3) dK_i/dF_i (0 where not active) [g/cm3].
        resid: Out, (n,) sum_j |d_ij - F_i D_ij|^2, the least-squares residual (0 where
            not active) [cm2].
        misfit_sum: Out, (n, 3) sum_j (d_ij - F_i D_ij), nhat_i times the stencil's
            translation against its neighbours (0 where not active) [cm].
        bond_sum_0: Out, (n, 3) sum_j D_ij (0 inside a regular lattice; 0 where not
            active) [cm].
    """
    # Zeroed here, row by row, rather than filled beforehand: the rows are then in cache
    # for the sums (a separate fill of (n, 3, 3) was a pass over memory).
    k[i] = 0.0
    resid[i] = 0.0
    _zero_matrix(dk_df, i)
    t0 = t1 = t2 = s0 = s1 = s2 = 0.0
    if active[i]:
        for b in range(start[i], start[i + 1]):
            j = other[b]
            d0 = x0[j, 0] - x0[i, 0]
            d1 = x0[j, 1] - x0[i, 1]
            d2 = x0[j, 2] - x0[i, 2]
            _affine_bond(f, i, d0, d1, d2, rest[b], rho0[j] / nhat[i], k, dk_df)
            m0 = x[j, 0] - x[i, 0] - (f[i, 0, 0] * d0 + f[i, 0, 1] * d1 + f[i, 0, 2] * d2)
            m1 = x[j, 1] - x[i, 1] - (f[i, 1, 0] * d0 + f[i, 1, 1] * d1 + f[i, 1, 2] * d2)
            m2 = x[j, 2] - x[i, 2] - (f[i, 2, 0] * d0 + f[i, 2, 1] * d1 + f[i, 2, 2] * d2)
            resid[i] += m0 * m0 + m1 * m1 + m2 * m2
            t0 += m0
            t1 += m1
            t2 += m2
            s0 += d0
            s1 += d1
            s2 += d2
    misfit_sum[i, 0], misfit_sum[i, 1], misfit_sum[i, 2] = t0, t1, t2
    bond_sum_0[i, 0], bond_sum_0[i, 1], bond_sum_0[i, 2] = s0, s1, s2


@numba.njit(cache=True, error_model="numpy", inline="always")
def _correction(i, active, w, rho0, rho_f, k, f_inv_t, dk_df, resid, misfit_sum, bond_sum_0,
                count, trace_a, b, fade_start, fade_end, crush_start, crush_end, stiffness,
                correction, dcorr, spring, eta, shift):
    """The correction w_i psi_i phi_i E_i of particle i and its factors for the bond forces.

    With t_i = misfit_sum_i / n_i the stencil's mean misfit (its translation against its
    neighbours, the centre sublattice's shift against the corners: 0 under every affine
    map), the misfit splits into eta_t = n_i |t_i|^2 / tr A_i and the rest,
    eta_i = resid_i / tr A_i - eta_t. The fade psi reads the rest only, and the translation
    adds kappa rho0 eta_t to the excess: E_i = e_i + kappa rho0_i eta_t.

    Args:
        i: The particle.
        active: Particles whose correction counts.
        w: Stretch weights [-].
        rho0: Reference density [g/cm3].
        rho_f: rho0 / det F [g/cm3].
        k: K_i = eq4_i(F_i D) - rho0_i [g/cm3].
        f_inv_t: (n, 3, 3) F_i^-T.
        dk_df: (n, 3, 3) dK_i/dF_i [g/cm3].
        resid: The least-squares residual sum_j |d_ij - F_i D_ij|^2 [cm2].
        misfit_sum: (n, 3) sum_j (d_ij - F_i D_ij) [cm].
        bond_sum_0: (n, 3) sum_j D_ij [cm].
        count: Reference bonds of each particle (n_i; all present where active).
        trace_a: sum_j |D_ij|^2 = tr A_i [cm2].
        b: (n, 3, 3) B_i = F_i A_i, so that spring_i B_i A_i^-1 = spring_i F_i.
        fade_start: The non-affinity eta where psi starts to fall from 1 [-]
            (:data:`NONAFFINE_FADE`).
        fade_end: The non-affinity eta where psi reaches 0 [-].
        crush_start: The compression rho_F / rho0 where phi starts to fall from 1 [-]
            (:data:`CRUSH_FADE`).
        crush_end: The compression where phi reaches 0 [-].
        stiffness: kappa, the translation's density per unit eta_t, in rho0 [-]
            (:data:`SUBLATTICE_STIFFNESS`).
        correction: Out, w_i psi_i phi_i E_i, e_i = max(rho_F - rho0, 0) - K_i (0 where not
            active) [g/cm3], phi_i the compression fade (:data:`CRUSH_FADE`, in
            c = rho_F / rho0); a_i times it is the stretch fade's factor q_i.
        dcorr: Out, (n, 3, 3) the factor of G_i / a_i before A^-1:
            w_i psi_i (phi_i (rho_F F^-T [rho_F > rho0] + dK_i/dF) + E_i phi'_i c_i F^-T)
            + spring_i B_i + s_i t_i (sum_j D_ij)^T [g/cm3] (minus the correction's
            gradient; dc/dF = -c F^-T).
        spring: Out, d(rho_ref)/d(eta) * 2 / tr A = 2 w_i E_i phi_i psi'_i / tr A_i
            [g/cm5]. With d(eta_i)/d(d_ij) = 2 (d_ij - F_i D_ij - t_i) / tr A_i at fixed
            F (the residual's gradient in F vanishes: F is its minimiser; the
            translation's, -2 n_i t_i (sum_j D_ij)^T / n_i, is the G-form term above),
            particle i's term pushes j by -a_i spring_i d_ij (the central term of
            :func:`hybrid_fx.particles.deformation.bond_forces`) + a_i spring_i F_i D_ij
            (in G_i, through dcorr's spring_i B_i).
        eta: Out, the non-affinity without the translation, eta_i [-].
        shift: Out, (n, 3) s_i t_i with s_i = 2 w_i psi_i phi_i kappa rho0_i / tr A_i
            - spring_i [g/cm4]: particle i's term pushes every bond's far end j by
            -a_i s_i t_i and i by the opposite.
    """
    correction[i] = 0.0
    spring[i] = 0.0
    eta[i] = 0.0
    shift[i, 0] = shift[i, 1] = shift[i, 2] = 0.0
    _zero_matrix(dcorr, i)
    if not active[i]:
        return
    t0, t1, t2 = (misfit_sum[i, 0] / count[i], misfit_sum[i, 1] / count[i],
                  misfit_sum[i, 2] / count[i])
    eta_t = count[i] * (t0 * t0 + t1 * t1 + t2 * t2) / trace_a[i]
    eta[i] = max(resid[i] / trace_a[i] - eta_t, 0.0)
    psi, dpsi = _smooth_fade(eta[i], fade_start, fade_end)
    crush = rho_f[i] / rho0[i]
    phi, dphi = _smooth_fade(crush, crush_start, crush_end)
    if psi == 0.0 or phi == 0.0:
        return
    compressed = rho_f[i] > rho0[i]
    e = (rho_f[i] - rho0[i] if compressed else 0.0) - k[i] + stiffness * rho0[i] * eta_t
    correction[i] = w[i] * psi * phi * e
    spring[i] = 2.0 * w[i] * e * phi * dpsi / trace_a[i]
    s = 2.0 * w[i] * psi * phi * stiffness * rho0[i] / trace_a[i] - spring[i]
    shift[i, 0], shift[i, 1], shift[i, 2] = s * t0, s * t1, s * t2
    # -d(w psi phi E)/dF through phi: dc/dF = -c F^-T, and dcorr carries -dC/dF.
    through_crush = w[i] * psi * e * dphi * crush
    for r in range(3):
        t = shift[i, r]
        for c in range(3):
            g = dk_df[i, r, c]
            if compressed:
                g += rho_f[i] * f_inv_t[i, r, c]
            dcorr[i, r, c] = (w[i] * psi * phi * g + through_crush * f_inv_t[i, r, c]
                              + spring[i] * b[i, r, c] + t * bond_sum_0[i, c])


@numba.njit(cache=True, error_model="numpy", parallel=True)
def affine_stencil(bonds, x, x0, a_inv, usable, nhat, rho0_local, trace_a, fade_start,
                   fade_end, crush_start, crush_end, stiffness, b, count, w, f, f_inv_t,
                   rho_f, active, k, dk_df, resid, misfit_sum, bond_sum_0, correction, dcorr,
                   spring, eta, shift):
    """The four passes of the correction, particle by particle in one pass; local.

    :func:`hybrid_fx.particles.deformation.bond_sums` (into b, count and w, all written:
    no pre-fill), then :func:`_affine_gradient`, :func:`_kernel_sum` and :func:`_correction`
    of each particle in turn: the second walk over a particle's bonds reads the neighbours
    the first just brought into cache. ``rho0_local`` holds the owned and halo particles' reference
    densities; the other arguments are as those functions'.
    """
    start, other, rest = bonds
    for i in numba.prange(start.shape[0] - 1):
        _zero_matrix(b, i)
        count[i] = 0
        w[i] = 1.0
        bond_sum(i, start, other, rest, x, x0, b, count, w)
        _affine_gradient(i, b, a_inv, usable, count, nhat, w, rho0_local, f, f_inv_t, rho_f,
                         active)
        _kernel_sum(i, start, other, rest, x, x0, f, active, rho0_local, nhat, k, dk_df,
                    resid, misfit_sum, bond_sum_0)
        _correction(i, active, w, rho0_local, rho_f, k, f_inv_t, dk_df, resid, misfit_sum,
                    bond_sum_0, count, trace_a, b, fade_start, fade_end, crush_start,
                    crush_end, stiffness, correction, dcorr, spring, eta, shift)

