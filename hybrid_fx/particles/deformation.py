"""Density from the least-squares deformation gradient of a particle's reference bonds.

The option ``numerics.density = "deformation_gradient"`` (docs/method.md, "Density under
uniaxial strain"). For particle i with reference bonds D_ij = X_j - X_i (reference positions)
and d_ij = x_j - x_i (current):

    A_i = sum_j D_ij D_ij^T  (constant),   B_i = sum_j d_ij D_ij^T,   F_i = B_i A_i^-1,
    rho_F,i = rho0_i / det F_i.

F_i is exact for any affine deformation, so rho_F = rho0 / lambda under uniaxial strain,
where the eq 4 kernel reads rho0 (3 / (2 + lambda^2))^(3/2). The particle's reference density
is then max(eq 4 kernel, rho_F): the kernel's singular repulsion stays for a bond crushed
out of line with its neighbours (contact, debris), and rho >= rho0 as before. rho_F counts only
for particles with neighbours on all sides (not on a body's faces, edges or corners, see
MAX_IMBALANCE) and while all their reference neighbours are in the pair list.

Stretched stencils. A bond stretched past the neighbour cutoff leaves the pair list, and a
rho_F that simply stopped counting then would jump (it gained 0.35% of the energy in one step of
the 80-degree grazing scene). So rho_F is faded out smoothly as bonds stretch: with
s = r_ij / r0_ij and phi(s) = 1 up to TAPER_START, a C1 smoothstep down to 0 at TAPER_END
(below the 1.25 r0 the pair list always holds),

    rho_eff,i = rho0_i + w_i (rho_F,i - rho0_i),   w_i = prod_j phi(s_ij),

and the reference density is max(eq 4, rho_eff). Under compression w = 1 and rho_eff = rho_F.

Gradient: d(det F)/dd_ij = det F F^-T A^-1 D_ij, so with a_i = m_i P_i / rho_i^2,
G_i = a_i w_i rho_F,i F_i^-T A_i^-1 and q_i = a_i w_i (rho_F,i - rho0_i), bond (i, j) pushes j
by (G_i + G_j) D_ij - (q_i + q_j) phi'/phi / r0_ij e_ij (e_ij the unit vector from i to j) and
i by the opposite (equal and opposite; det F and bond lengths are rotation invariant, so
angular momentum is kept too).

Bonded pairs. Under uniaxial strain below lambda = 0.87 the lattice's second neighbours (one
cell apart along the strain) come inside the eq 5 support 2 h and would add contact density on
top of the exact rho_F. So the contact term is left out (the pair's r0 is set to -1) for a pair
of one body whose particles both have a usable stencil (a rest property) and whose reference
distance is below BONDED_REACH (h_i + h_j), about 2.5 rest distances: their approach is in
their deformation gradients, or, once a stencil breaks, in the eq 4 bonds between them. Pairs
further apart in the reference (a plate folding onto itself) keep eq 5. The marking depends
only on reference data, so it never changes during a run: marking by the current stencil
instead switched eq 5 on and off at pair-list rebuilds and gained 5% of the energy in the
20 km/s scene (docs/method.md).

Bond passes. The stencil sums run over :class:`Bonds`, each owned particle's reference
bonds seen from its own end, particle by particle on numba's threads: a particle writes only
its own sums, so no thread shares one and the result does not depend on the number of
threads. The bond forces push both ends, and take each bond once, with a sum per thread.

All functions are local, compiled and never raise.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import numpy.typing as npt

from hybrid_fx.particles.kernels import NO_BINS
from hybrid_fx.threads import chunk, threads_for

#: rho_F counts only above the eq 4 density times (1 + DET_TOLERANCE): F's determinant comes
#: from sums over the stencil, whose round-off a rigid motion must not turn into rho > rho0.
DET_TOLERANCE = 1e-12

#: Smallest eigenvalue ratio of A_i for which rho_F is used: bonds spanning a plane or a line
#: (a body's edges and corners) give a singular A_i.
MIN_CONDITION = 0.05
#: Largest stencil imbalance |sum_j D_ij| / sum_j |D_ij| for which rho_F is used. With
#: neighbours on all sides, sum_j D_ij = 0 and F does not depend on the particle's own
#: position; on a body's face (neighbours on one side) F's normal column is the particle's
#: height above its neighbours, so det F -> 0 when it sinks into their plane with its bonds
#: only 18% short, and rho_F -> infinity (the default demo blew up so). Faces, edges and
#: corners keep eq 4; the imbalance of interior particles of graded meshes is a few %.
MAX_IMBALANCE = 0.2
#: Bond stretch s = r / r0 where rho_F starts to fade, and where it is gone (below the pair
#: list's reach of 1.25 r0, so that a bond cannot leave the list while rho_F still counts).
TAPER_START, TAPER_END = 1.1, 1.2
#: A stretch this far below TAPER_START has phi = 1 whatever the rounding of r and r / r0,
#: so the bond kernels skip the square root there.
_UNFADED = 0.95 * TAPER_START
#: Bonded pairs: reference distance below this times h_i + h_j (2 h ~ the rest distance r0;
#: takes the lattice neighbours up to two cells apart, 2.31 r0 on a regular lattice).
BONDED_REACH = 2.5
#: Owned particles per thread below which :func:`bond_forces` runs on one thread (its
#: per-thread sums cost more than they save; about 4 bonds per particle).
MIN_PARTICLES_PER_THREAD = 5_000


class Bonds(NamedTuple):
    """Each owned particle's reference bonds, seen from its own end (compressed rows); local.

    Bond k of owned particle i (start[i] <= k < start[i + 1]) joins it to local particle
    ``other[k]`` (owned or halo) at reference rest distance ``rest[k]`` [cm]; a bond between
    two owned particles is listed at both ends. Made once per pair list
    (:func:`reference_bonds`); numba takes it as one argument.
    """

    start: npt.NDArray[np.int64]
    other: npt.NDArray[np.int32]
    rest: npt.NDArray[np.float64]


@numba.njit(cache=True)
def _bond_rows(pi, pj, r0, n):
    start = np.zeros(n + 1, np.int64)
    for p in range(pi.shape[0]):
        if r0[p] > 0.0:
            if pi[p] < n:
                start[pi[p] + 1] += 1
            if pj[p] < n:
                start[pj[p] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    other = np.empty(start[n], np.int32)
    rest = np.empty(start[n])
    fill = start[:n].copy()
    for p in range(pi.shape[0]):
        if r0[p] > 0.0:
            for a, b in ((pi[p], pj[p]), (pj[p], pi[p])):
                if a < n:
                    other[fill[a]] = b
                    rest[fill[a]] = r0[p]
                    fill[a] += 1
    return start, other, rest


def reference_bonds(pi: npt.NDArray[np.int32], pj: npt.NDArray[np.int32],
                    r0: npt.NDArray[np.float64], *, size_local: int) -> Bonds:
    """The reference pairs (r0 > 0) of a pair list as :class:`Bonds` of the owned particles.

    Args:
        pi: First particle of each pair.
        pj: Second particle of each pair.
        r0: Reference rest distance of each pair [cm] (> 0: a reference bond).
        size_local: Number of owned particles (local indices below it).
    """
    return Bonds(*_bond_rows(pi, pj, r0, size_local))


def bonded_pairs(pi, pj, r0, x0, h, body, full_stencil):
    """r0 with bonded non-reference pairs marked -1 (see the module notes); local.

    Args:
        pi: First particle of each pair.
        pj: Second particle of each pair.
        r0: Reference rest distance of each pair [cm] (0 for non-reference pairs).
        x0: Reference positions (n, 3) [cm].
        h: Particle radii [cm].
        body: Body index per particle.
        full_stencil: Per particle, whether its stencil is usable (from rest).
    """
    return _bonded_rest(pi, pj, r0, np.ascontiguousarray(x0), h, body, full_stencil,
                        BONDED_REACH)


@numba.njit(cache=True, error_model="numpy")
def _bonded_rest(pi, pj, r0, x0, h, body, full_stencil, reach):
    """:func:`bonded_pairs` in one pass (numpy's temporaries were half a list rebuild)."""
    out = r0.copy()
    for p in range(pi.shape[0]):
        i, j = pi[p], pj[p]
        if r0[p] != 0.0 or body[i] != body[j] or not (full_stencil[i] and full_stencil[j]):
            continue
        d0, d1, d2 = x0[i, 0] - x0[j, 0], x0[i, 1] - x0[j, 1], x0[i, 2] - x0[j, 2]
        if np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) < reach * (h[i] + h[j]):
            out[p] = -1.0
    return out


def stencil_imbalance(pi: npt.NDArray[np.int32], pj: npt.NDArray[np.int32],
                      r0: npt.NDArray[np.float64], x0: npt.NDArray[np.float64]
                      ) -> npt.NDArray[np.float64]:
    """|sum_j D_ij| / sum_j |D_ij| over each particle's reference bonds (n,); local."""
    ref = r0 > 0.0
    i, j = pi[ref], pj[ref]
    d = x0[j] - x0[i]
    n = x0.shape[0]
    total, length = np.zeros((n, 3)), np.zeros(n)
    np.add.at(total, i, d)
    np.add.at(total, j, -d)
    norm = np.linalg.norm(d, axis=1)
    np.add.at(length, i, norm)
    np.add.at(length, j, norm)
    return np.linalg.norm(total, axis=1) / np.maximum(length, np.finfo(float).tiny)


def stencil_inverse(a_sum: npt.NDArray[np.float64], count: npt.NDArray[np.int64],
                    nhat: npt.NDArray[np.float64], imbalance: npt.NDArray[np.float64]
                    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """A_i^-1 (n, 3, 3) and which particles may use rho_F; local.

    Args:
        a_sum: A_i = sum_j D_ij D_ij^T at rest [cm2], (n, 3, 3).
        count: Reference bonds found at rest.
        nhat: Reference bonds expected.
        imbalance: |sum_j D_ij| / sum_j |D_ij| at rest: 0 for a stencil with neighbours
            on all sides, 0.58 for a particle on a body's face.
    """
    eig = np.linalg.eigvalsh(a_sum)
    usable = ((count == np.rint(nhat).astype(np.int64)) & (eig[:, 0] > MIN_CONDITION * eig[:, 2])
              & (imbalance < MAX_IMBALANCE))
    inv = np.zeros_like(a_sum)
    if usable.any():
        inv[usable] = np.linalg.inv(a_sum[usable])
    return inv, usable


@numba.njit(cache=True, error_model="numpy", inline="always")
def _fade(s):
    """(phi, dphi/ds) of a bond stretch s: 1 to TAPER_START, C1 smoothstep to 0 at TAPER_END."""
    if s <= TAPER_START:
        return 1.0, 0.0
    if s >= TAPER_END:
        return 0.0, 0.0
    width = TAPER_END - TAPER_START
    t = (s - TAPER_START) / width
    return 1.0 - t * t * (3.0 - 2.0 * t), -6.0 * t * (1.0 - t) / width


@numba.njit(cache=True, error_model="numpy", inline="always")
def bond_sum(i, start, other, rest, x, x0, b, count, w):
    """:func:`bond_sums` of particle i alone."""
    # The sums in scalars: stores to b would have to be reloaded around every load of x
    # (numba cannot tell the arrays apart). Same additions in the same order as into b.
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    yi0, yi1, yi2 = x0[i, 0], x0[i, 1], x0[i, 2]
    s00 = s01 = s02 = s10 = s11 = s12 = s20 = s21 = s22 = 0.0
    wi = 1.0
    for k in range(start[i], start[i + 1]):
        j = other[k]
        d0, d1, d2 = x[j, 0] - xi0, x[j, 1] - xi1, x[j, 2] - xi2
        e0, e1, e2 = x0[j, 0] - yi0, x0[j, 1] - yi1, x0[j, 2] - yi2
        s00 += d0 * e0
        s01 += d0 * e1
        s02 += d0 * e2
        s10 += d1 * e0
        s11 += d1 * e1
        s12 += d1 * e2
        s20 += d2 * e0
        s21 += d2 * e1
        s22 += d2 * e2
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        if r2 <= (_UNFADED * rest[k]) ** 2:
            continue  # well inside the taper's start: phi = 1 without the square root
        phi, _ = _fade(np.sqrt(r2) / rest[k])
        wi *= phi
    b[i, 0, 0] += s00
    b[i, 0, 1] += s01
    b[i, 0, 2] += s02
    b[i, 1, 0] += s10
    b[i, 1, 1] += s11
    b[i, 1, 2] += s12
    b[i, 2, 0] += s20
    b[i, 2, 1] += s21
    b[i, 2, 2] += s22
    count[i] += start[i + 1] - start[i]
    w[i] *= wi


@numba.njit(cache=True, error_model="numpy", parallel=True)
def bond_sums(bonds, x, x0, b, count, w):
    """One pass over the reference bonds: B_i, bond counts and stretch weights; local.

    For each owned particle i of ``bonds`` (:class:`Bonds`), adds
    sum_j (x_j - x_i)(X_j - X_i)^T to b[i] (3, 3), its number of bonds to count[i], and
    multiplies w[i] (pre-filled with 1) by phi(r / r0) of every bond.
    """
    start, other, rest = bonds
    for i in numba.prange(start.shape[0] - 1):
        bond_sum(i, start, other, rest, x, x0, b, count, w)


@numba.njit(cache=True, error_model="numpy", inline="always")
def stencil_gradient(b, a_inv, i, f, f_inv_t):
    """F = B_i A_i^-1 into f (3, 3) and, where det F > 0, F^-T into f_inv_t (3, 3); det F.

    Shared by both stencil densities (:func:`gradient_density`,
    :func:`hybrid_fx.particles.affine_correction.affine_stencil`).
    """
    for r in range(3):
        for c in range(3):
            f[r, c] = (b[i, r, 0] * a_inv[i, 0, c] + b[i, r, 1] * a_inv[i, 1, c]
                       + b[i, r, 2] * a_inv[i, 2, c])
    # Cofactors: det F F^-T = cof(F).
    c00 = f[1, 1] * f[2, 2] - f[1, 2] * f[2, 1]
    c01 = f[1, 2] * f[2, 0] - f[1, 0] * f[2, 2]
    c02 = f[1, 0] * f[2, 1] - f[1, 1] * f[2, 0]
    det = f[0, 0] * c00 + f[0, 1] * c01 + f[0, 2] * c02
    if det <= 0.0:
        return det
    f_inv_t[0, 0] = c00 / det
    f_inv_t[0, 1] = c01 / det
    f_inv_t[0, 2] = c02 / det
    f_inv_t[1, 0] = (f[0, 2] * f[2, 1] - f[0, 1] * f[2, 2]) / det
    f_inv_t[1, 1] = (f[0, 0] * f[2, 2] - f[0, 2] * f[2, 0]) / det
    f_inv_t[1, 2] = (f[0, 1] * f[2, 0] - f[0, 0] * f[2, 1]) / det
    f_inv_t[2, 0] = (f[0, 1] * f[1, 2] - f[0, 2] * f[1, 1]) / det
    f_inv_t[2, 1] = (f[0, 2] * f[1, 0] - f[0, 0] * f[1, 2]) / det
    f_inv_t[2, 2] = (f[0, 0] * f[1, 1] - f[0, 1] * f[1, 0]) / det
    return det


@numba.njit(cache=True, error_model="numpy")
def gradient_density(b, a_inv, usable, count, nhat, w, rho0, rho_kernel, rho_eff, weighted,
                     excess, f_inv_t):
    """rho_eff where it exceeds the eq 4 density (else 0), with the factors of its gradient.

    Args:
        b: (n, 3, 3) B_i = sum_j d_ij D_ij^T [cm2].
        a_inv: (n, 3, 3) A_i^-1 [1/cm2].
        usable: Particles whose stencil may use rho_F.
        count: Reference bonds found in the pair list now.
        nhat: Reference bonds expected (rho_F needs them all).
        w: Stretch weights prod_j phi(s_ij).
        rho0: Reference density [g/cm3].
        rho_kernel: The eq 4 reference density [g/cm3]; rho_eff counts only above it.
        rho_eff: Out, rho0 + w (rho_F - rho0) where it counts, else 0 [g/cm3].
        weighted: Out, w rho_F where it counts, else 0 [g/cm3].
        excess: Out, w (rho_F - rho0) where it counts, else 0 [g/cm3].
        f_inv_t: Out, (n, 3, 3) F^-T where rho_eff counts.
    """
    n = rho_eff.shape[0]
    f = np.empty((3, 3))
    inv_t = np.empty((3, 3))
    for i in range(n):
        rho_eff[i] = 0.0
        weighted[i] = 0.0
        excess[i] = 0.0
        if not usable[i] or count[i] != nhat[i] or w[i] <= 0.0:
            continue
        det = stencil_gradient(b, a_inv, i, f, inv_t)
        if det <= 0.0:
            continue  # inverted stencil: only the kernel's repulsion is meaningful
        rf = rho0[i] / det
        re = rho0[i] + w[i] * (rf - rho0[i])
        if re <= rho_kernel[i] * (1.0 + DET_TOLERANCE):
            continue  # (a rigid motion must leave rho = rho0 exactly, not rho0 (1 + eps))
        rho_eff[i] = re
        weighted[i] = w[i] * rf
        excess[i] = w[i] * (rf - rho0[i])
        f_inv_t[i] = inv_t


@numba.njit(cache=True, error_model="numpy")
def _bond_force_rows(lo, hi, start, other, rest, x, x0, g, q, spring, shift, level,
                     pass_level, force):
    """:func:`bond_forces` of the bonds of owned particles [lo, hi); each bond once."""
    for i in range(lo, hi):
        for k in range(start[i], start[i + 1]):
            j = other[k]
            if j < i:
                continue  # a bond of two owned particles: its lower end takes it
            wi = wj = 1.0
            if pass_level >= 0:  # (a pass of one bin's terms)
                wi = 1.0 if level[i] == pass_level else 0.0
                wj = 1.0 if level[j] == pass_level else 0.0
                if wi == 0.0 and wj == 0.0:
                    continue
            d0 = x0[j, 0] - x0[i, 0]
            d1 = x0[j, 1] - x0[i, 1]
            d2 = x0[j, 2] - x0[i, 2]
            ex, ey, ez = x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2]
            c = wi * spring[i] + wj * spring[j]
            qs = wi * q[i] + wj * q[j]
            if qs != 0.0:
                r = np.sqrt(ex * ex + ey * ey + ez * ez)
                phi, dphi = _fade(r / rest[k])
                if dphi != 0.0 and phi != 0.0:  # (phi = 0 makes w = 0 and q = 0 at both ends)
                    c += qs * dphi / (phi * rest[k] * r)
            for a in range(3):
                fa = ((wi * g[i, 3 * a] + wj * g[j, 3 * a]) * d0
                      + (wi * g[i, 3 * a + 1] + wj * g[j, 3 * a + 1]) * d1
                      + (wi * g[i, 3 * a + 2] + wj * g[j, 3 * a + 2]) * d2)
                e = ex if a == 0 else (ey if a == 1 else ez)
                fa += wj * shift[j, a] - wi * shift[i, a] - c * e
                force[j, a] += fa
                force[i, a] -= fa


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _bond_force_threads(nt, start, other, rest, x, x0, g, q, spring, shift, level, pass_level,
                        force):
    n = start.shape[0] - 1
    buf = np.empty((nt, force.shape[0], 3))  # bonds push both ends: one sum per thread
    for t in numba.prange(nt):
        buf[t] = 0.0
        lo, hi = chunk(n, t, nt)
        _bond_force_rows(lo, hi, start, other, rest, x, x0, g, q, spring, shift, level,
                         pass_level, buf[t])
    for i in numba.prange(force.shape[0]):
        for t in range(nt):
            for a in range(3):
                force[i, a] += buf[t, i, a]


def bond_forces(bonds, x, x0, g, q, spring, shift, force, *, level=None, pass_level=0):
    """Add -dU0/dx of the stencil density's terms to force (n, 3) [g cm/us^2]; local.

    Bond (i, j) pushes j by (G_i + G_j) D_ij - (spring_i + spring_j) d_ij
    - (q_i + q_j) phi'/(phi r0 r) d_ij - shift_i + shift_j, with D_ij = X_j - X_i and
    d_ij = x_j - x_i, and i by the opposite. The bonds are split over numba's threads by
    owned particle, each thread with sums of its own (as the pair kernels).

    Args:
        bonds: The owned particles' reference bonds (:class:`Bonds`).
        x: Current positions of the owned and halo particles (n, 3) [cm].
        x0: Reference positions of the owned and halo particles (n, 3) [cm].
        g: (n, 9) G_i = a_i w_i rho_F,i F_i^-T A_i^-1 row-major, 0 where rho_eff does not
            count [g/us^2].
        q: (n,) q_i = a_i w_i (rho_F,i - rho0_i), 0 where rho_eff does not count
            [g cm2/us^2].
        spring: (n,) the central factor of the affine correction's non-affinity fade
            (:func:`hybrid_fx.particles.affine_correction.affine_stencil`); 0 for the max
            form [g/us^2].
        shift: (n, 3) the affine correction's translation term (0 for the max form)
            [g cm/us^2].
        force: (n, 3) accumulates the forces [g cm/us^2] (halo rows come out incomplete).
        level: (n,) each particle's step bin, or None (all in bin 0): then only the terms of
            the particles in bin ``pass_level`` push (:func:`.kernels.pair_forces`).
        pass_level: The bin whose terms the call takes.
    """
    start, other, rest = bonds
    if level is None:
        level, pass_level = NO_BINS, -1  # every term, no bin to read
    nt = threads_for(start.shape[0] - 1, MIN_PARTICLES_PER_THREAD)
    if nt == 1:
        _bond_force_rows(0, start.shape[0] - 1, start, other, rest, x, x0, g, q, spring, shift,
                         level, pass_level, force)
    else:
        _bond_force_threads(nt, start, other, rest, x, x0, g, q, spring, shift, level,
                            pass_level, force)
