"""The six 5-node pyramids of a hexahedron and their hydrostatic tension energy (eq 11).

Each pyramid is one face of the hexahedron (4 corner particles) with the cell's centre particle
as apex. A face need not stay planar, so a pyramid is measured as 4 tetrahedra (apex p, face
centroid g = mean of the 4 corners, corner a, next corner b around the face):

    V = sum_faces-edges det(a - p, b - p, g - p) / 6

With :data:`FACES` ordered so that (a - g) x (b - g) points out of the cell, every tetrahedron
of a valid element is positive, and the six pyramids sum to the volume enclosed by the
hexahedron's surface faceted into 24 triangles through the face centroids (whatever the apex).

Eq 11, with J_k = V_k / V0_k the pyramid's Jacobian and Lambda the unit step:

    U1 = sum_k (1 - D) V0_k kappa (J_k - 1)^2 / 2    for J_k > 1 only

(compression is the particles' business, eqs 1-5). The forces are its exact gradient: each
tetrahedron's volume gradient is a cross product, and the centroid's share goes 1/4 to each of
the face's corners. Units: cm, cm3, Mbar, Mbar cm3, Mbar cm2 (= g cm/us^2).
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from hybrid_fx.elements.hexahedron import MIN_ELEMENTS_PER_THREAD
from hybrid_fx.threads import chunk, threads_for

#: Hexahedron faces as corner cycles (DOLFINx order), each ordered so that the right-hand rule
#: gives the outward normal: x = 0, x = 1, y = 0, y = 1, z = 0, z = 1.
FACES = np.array(
    [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]],
    dtype=np.int64,
)
FACES.setflags(write=False)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _centroid_from_apex(x, xc, e, f):
    """Face f's centroid g minus the apex (centre particle) of element e; local."""
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    for i in range(4):
        g0 += 0.25 * x[e, FACES[f, i], 0]
        g1 += 0.25 * x[e, FACES[f, i], 1]
        g2 += 0.25 * x[e, FACES[f, i], 2]
    return g0 - xc[e, 0], g1 - xc[e, 1], g2 - xc[e, 2]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _corners_from_apex(x, xc, e, a, b):
    """Corners a and b of element e relative to its apex (centre particle); local."""
    return (x[e, a, 0] - xc[e, 0], x[e, a, 1] - xc[e, 1], x[e, a, 2] - xc[e, 2],
            x[e, b, 0] - xc[e, 0], x[e, b, 1] - xc[e, 1], x[e, b, 2] - xc[e, 2])


@numba.njit(cache=True, error_model="numpy", inline="always")
def _pyramid_volume(x, xc, e, f, w0, w1, w2):
    """Volume of pyramid f of element e: four tetrahedra (apex, face centroid w, edge)."""
    v = 0.0
    for i in range(4):
        u0, u1, u2, t0, t1, t2 = _corners_from_apex(x, xc, e, FACES[f, i], FACES[f, (i + 1) % 4])
        v += w0 * (u1 * t2 - u2 * t1) + w1 * (u2 * t0 - u0 * t2) + w2 * (u0 * t1 - u1 * t0)
    return v / 6.0


@numba.njit(cache=True, error_model="numpy")
def _volumes(x, xc, out):
    """Six pyramid volumes of every element into out (n, 6); local."""
    for e in range(x.shape[0]):
        for f in range(6):
            w0, w1, w2 = _centroid_from_apex(x, xc, e, f)
            out[e, f] = _pyramid_volume(x, xc, e, f, w0, w1, w2)


def _checked(x: npt.ArrayLike, xc: npt.ArrayLike) -> tuple[npt.NDArray, npt.NDArray]:
    x = np.ascontiguousarray(x, dtype=np.float64)
    xc = np.ascontiguousarray(xc, dtype=np.float64)
    if x.ndim != 3 or x.shape[1:] != (8, 3):
        raise ValueError(f"corners: expected shape (n, 8, 3), got {x.shape}")
    if xc.shape != (x.shape[0], 3):
        raise ValueError(f"centres: expected shape ({x.shape[0]}, 3), got {xc.shape}")
    return x, xc


def pyramid_volumes(x: npt.ArrayLike, xc: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Signed volumes of the six pyramids of each element; local.

    Args:
        x: Corner positions [cm], (n, 8, 3), DOLFINx order.
        xc: Centre-particle positions [cm], (n, 3).

    Returns:
        (n, 6) volumes [cm3] in :data:`FACES` order.
    """
    x, xc = _checked(x, xc)
    out = np.zeros((x.shape[0], 6))
    _volumes(x, xc, out)
    return out


def reference_pyramid_volumes(X0: npt.ArrayLike, Xc: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Reference volumes V0_k of eq 11; local.

    Args:
        X0: Reference corner positions [cm], (n, 8, 3), DOLFINx order.
        Xc: Reference centre-particle positions [cm], (n, 3).

    Returns:
        (n, 6) reference pyramid volumes [cm3] in :data:`FACES` order.

    Raises:
        ValueError: On a wrong shape, or a pyramid of non-positive volume (an inverted
            element, or a centre particle outside its cell), which J = V/V0 cannot use.
    """
    v = pyramid_volumes(X0, Xc)
    bad = np.flatnonzero(~np.all(v > 0.0, axis=1))
    if bad.size:
        raise ValueError(f"{bad.size} element(s) with a non-positive reference pyramid volume, "
                         f"first {bad[0]}: {v[bad[0]]} cm3")
    return v


@numba.njit(cache=True, error_model="numpy")
def _tension_kernel_range(lo, hi, x, xc, V0p, kappa, D, active, energy, fcorner, fcentre, J):
    """:func:`tension_kernel` over the elements [lo, hi); local."""
    du = np.empty((4, 3))  # dV/d(corner i of the face), centroid share not yet added
    dg = np.empty(3)  # dV/dg
    for e in range(lo, hi):
        if not active[e]:
            continue  # a failed element carries nothing: skip all of its arithmetic
        for f in range(6):
            w0, w1, w2 = _centroid_from_apex(x, xc, e, f)
            jk = _pyramid_volume(x, xc, e, f, w0, w1, w2) / V0p[e, f]
            J[e, f] = jk
            if jk <= 1.0:
                # Compression and rest (most pyramids, most of the time): no tension energy
                # and no force (eq 11's step), so the gradient is not needed.
                continue
            du[:, :] = 0.0
            dg[:] = 0.0
            for i in range(4):
                ia = (i + 1) % 4
                u0, u1, u2, t0, t1, t2 = _corners_from_apex(x, xc, e, FACES[f, i],
                                                            FACES[f, ia])
                # 6 V_tet = u . (t x w): d/du = t x w, d/dt = w x u, d/dw = u x t
                du[i, 0] += t1 * w2 - t2 * w1
                du[i, 1] += t2 * w0 - t0 * w2
                du[i, 2] += t0 * w1 - t1 * w0
                du[ia, 0] += w1 * u2 - w2 * u1
                du[ia, 1] += w2 * u0 - w0 * u2
                du[ia, 2] += w0 * u1 - w1 * u0
                dg[0] += u1 * t2 - u2 * t1
                dg[1] += u2 * t0 - u0 * t2
                dg[2] += u0 * t1 - u1 * t0
            coef = (1.0 - D[e]) * kappa[e] * (jk - 1.0)  # dU1/dV
            energy[e] += 0.5 * coef * (jk - 1.0) * V0p[e, f]
            # The apex p enters u, t and w with -1: dV/dp = -(sum of the other gradients);
            # the corners get their own share plus 1/4 of dV/dg through g.
            scale = coef / 6.0
            for i in range(4):
                k = FACES[f, i]
                for m in range(3):
                    gk = du[i, m] + 0.25 * dg[m]
                    fcorner[e, k, m] -= scale * gk
                    fcentre[e, m] += scale * gk


def tension_kernel(x, xc, V0p, kappa, D, active, energy, fcorner, fcentre, J):
    """Eq 11 energy, forces and pyramid Jacobians of every active element; local, never raises.

    Accumulates into energy (n,), fcorner (n, 8, 3), fcentre (n, 3) and writes J (n, 6), all
    pre-zeroed; rows of inactive elements are left untouched. See :func:`tension_forces`.
    """
    n = x.shape[0]
    nt = threads_for(n, MIN_ELEMENTS_PER_THREAD)
    if nt == 1:
        _tension_kernel_range(0, n, x, xc, V0p, kappa, D, active, energy, fcorner, fcentre, J)
    else:
        _tension_kernel_threads(nt, x, xc, V0p, kappa, D, active, energy, fcorner, fcentre, J)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _tension_kernel_threads(nt, x, xc, V0p, kappa, D, active, energy, fcorner, fcentre, J):
    n = x.shape[0]
    for t in numba.prange(nt):
        lo, hi = chunk(n, t, nt)
        _tension_kernel_range(lo, hi, x, xc, V0p, kappa, D, active, energy, fcorner,
                              fcentre, J)


def tension_forces(
    *,
    x: npt.ArrayLike,
    xc: npt.ArrayLike,
    V0p: npt.ArrayLike,
    kappa: npt.ArrayLike,
    D: npt.ArrayLike,
    active: npt.ArrayLike,
) -> tuple[npt.NDArray[np.float64], ...]:
    """Hydrostatic tension energy (eq 11) and its exact forces per element; local.

    Args:
        x: Current corner positions [cm], (n, 8, 3), DOLFINx order.
        xc: Current centre-particle positions [cm], (n, 3).
        V0p: Reference pyramid volumes from :func:`reference_pyramid_volumes` [cm3], (n, 6).
        kappa: Bulk moduli [Mbar], (n,).
        D: Normal damage [-], (n,), in [0, 1].
        active: (n,) bool; False for failed elements, which contribute nothing and cost nothing.

    Returns:
        energy: (n,) U1 per element [Mbar cm3].
        forces_corners: (n, 8, 3) -dU1/dx_k [Mbar cm2 = g cm/us^2].
        forces_centre: (n, 3) -dU1/dxc [Mbar cm2].
        J: (n, 6) pyramid Jacobians V/V0 [-] in :data:`FACES` order; 0 for inactive elements
            (not computed; 0 reads as "no tension" to anything that thresholds J - 1).
    """
    x, xc = _checked(x, xc)
    n = x.shape[0]
    V0p = np.ascontiguousarray(V0p, dtype=np.float64)
    kappa, D = (np.ascontiguousarray(a, dtype=np.float64) for a in (kappa, D))
    active = np.ascontiguousarray(active, dtype=np.bool_)
    for name, a, shape in (("V0p", V0p, (n, 6)), ("kappa", kappa, (n,)), ("D", D, (n,)),
                           ("active", active, (n,))):
        if a.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    energy = np.zeros(n)
    fcorner = np.zeros((n, 8, 3))
    fcentre = np.zeros((n, 3))
    J = np.zeros((n, 6))
    tension_kernel(x, xc, V0p, kappa, D, active, energy, fcorner, fcentre, J)
    return energy, fcorner, fcentre, J


def mean_tensile_pressure(
    *, J: npt.ArrayLike, V0p: npt.ArrayLike, kappa: npt.ArrayLike, D: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Element tensile pressure P of eqs 24-26: -dU1/dV averaged over the pyramids; local.

    Each pyramid's tensile pressure is -dU1/dV_k = (1 - D) kappa (J_k - 1) for J_k > 1 (else 0);
    the element's is their reference-volume-weighted mean, so uniform dilation gives
    (1 - D) kappa (J - 1) and P already carries the damage, as eq 26 needs.

    Args:
        J: Pyramid Jacobians [-], (n, 6).
        V0p: Reference pyramid volumes [cm3], (n, 6).
        kappa: Bulk moduli [Mbar], (n,).
        D: Normal damage [-], (n,).

    Returns:
        (n,) tensile pressure [Mbar], >= 0.
    """
    J = np.ascontiguousarray(J, dtype=np.float64)
    V0p = np.ascontiguousarray(V0p, dtype=np.float64)
    kappa = np.broadcast_to(np.asarray(kappa, np.float64), J.shape[:1])
    D = np.broadcast_to(np.asarray(D, np.float64), J.shape[:1])
    out = np.empty(J.shape[0])
    _mean_tensile_pressure(J, V0p, kappa, D, out)
    return out


@numba.njit(cache=True, error_model="numpy")
def _mean_tensile_pressure(J, V0p, kappa, D, out):
    for e in range(J.shape[0]):
        weighted = 0.0
        volume = 0.0
        for k in range(J.shape[1]):
            stretch = J[e, k] - 1.0
            if stretch < 0.0:  # (a NaN stays NaN, as with np.maximum)
                stretch = 0.0
            weighted += V0p[e, k] * stretch
            volume += V0p[e, k]
        out[e] = (1.0 - D[e]) * kappa[e] * (weighted / volume)
