"""Hexahedron kinematics and elastic shear energy (eq 12, isochoric part), one-point rule.

Corner order is DOLFINx/basix: corner k sits at the reference point
((k & 1), (k >> 1) & 1, (k >> 2) & 1) of [0, 1]^3, and the trilinear shape function is
N_k(xi) = prod_d (xi_d if bit d of k else 1 - xi_d).

Kinematics are evaluated once, at the element centroid xi = (1/2, 1/2, 1/2):

    B_k = dN_k/dX = J0^-T dN_k/dxi,   J0 = sum_k X_k (x) dN_k/dxi     (reference gradients)
    F   = sum_k x_k (x) B_k                                           (deformation gradient)

The one-point F does not see the hexahedron's hourglass modes; the report controls them with
the six pyramids' volumes (eq 11, :mod:`hybrid_fx.elements.pyramid`) and the particles' kernel
density (eqs 4-5), not with hourglass stiffness here.

Eq 12 is read as DESIGN.md section 5 says: the *isochoric* strain carries the shear energy, so
that the element adds no bulk stiffness on top of the particles' EOS:

    Cbar = J^(-2/3) F^T F,   Ebar = (Cbar - I)/2,   Ee = Ebar - Ep,   U2 = (1 - d) V0 mu Ee:Ee

with the element's plastic strain Ep (symmetric) split additively from Ebar. Its forces are the
exact gradient: with Sbar = dU2/dEbar = 2 (1 - d) V0 mu Ee,

    dU2/dC = J^(-2/3)/2 [Sbar - (Sbar:C)/3 C^-1],   dU2/dF = 2 F dU2/dC,   dU2/dx_k = dU2/dF B_k.

J^(-2/3) is taken as (J^2)^(-1/3) = det(C)^(-1/3): the energy is a function of C only, so an
inverted element (J < 0) is handled as its mirror image instead of producing NaN; a degenerate
one (J = 0) contributes nothing.
Units: lengths cm, volumes cm3, moduli and stresses Mbar, energies Mbar cm3, forces Mbar cm2
(= g cm/us^2).
"""

from __future__ import annotations

import numba
import numpy as np
import numpy.typing as npt

from hybrid_fx.threads import chunk, threads_for

#: Reference coordinates of the 8 corners, (8, 3), DOLFINx order.
CORNERS = np.array([[(k >> d) & 1 for d in range(3)] for k in range(8)], dtype=np.float64)
#: dN_k/dxi_d at the centroid: each factor not differentiated is 1/2 there, so +-1/4.
_DN_CENTROID = (2.0 * CORNERS - 1.0) / 4.0

# 2-point Gauss rule per direction: det J of a trilinear hexahedron has degree <= 2 in each
# reference coordinate, so 2 x 2 x 2 points integrate the volume exactly.
_G1 = 0.5 + np.array([-0.5, 0.5]) / np.sqrt(3.0)
_GAUSS = np.array([[a, b, c] for c in _G1 for b in _G1 for a in _G1])
_FACTORS = np.where(CORNERS[None] > 0.5, _GAUSS[:, None, :], 1.0 - _GAUSS[:, None, :])
_SIGNS = 2.0 * CORNERS - 1.0
_DN_GAUSS = np.stack(
    [_SIGNS[None, :, d] * np.prod(np.delete(_FACTORS, d, axis=2), axis=2) for d in range(3)],
    axis=2,
)  # (gauss point, corner, d)
for _table in (CORNERS, _DN_CENTROID, _GAUSS, _DN_GAUSS):
    _table.setflags(write=False)
del _table, _FACTORS, _SIGNS, _G1

#: Elements per thread below which a kernel runs on one thread (numba's threads cost a
#: few microseconds to start).
MIN_ELEMENTS_PER_THREAD = 2_000


def _checked_corners(x: npt.ArrayLike, name: str) -> npt.NDArray[np.float64]:
    corners = np.ascontiguousarray(x, dtype=np.float64)
    if corners.ndim != 3 or corners.shape[1:] != (8, 3):
        raise ValueError(f"{name}: expected hexahedron corners of shape (n, 8, 3), "
                         f"got {corners.shape}")
    return corners


def reference_gradients(X0: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Centroid gradients of the trilinear shape functions w.r.t. reference coordinates; local.

    Args:
        X0: Reference corner positions [cm], (n, 8, 3), DOLFINx order.

    Returns:
        B: (n, 8, 3) dN_k/dX at xi = (1/2, 1/2, 1/2) [1/cm]; sum_k B_k = 0 and
        sum_k X_k (x) B_k = I for every element.

    Raises:
        ValueError: On a wrong shape, or an element whose centroid Jacobian is not positive
            (inverted or degenerate in the reference configuration).
    """
    corners = _checked_corners(X0, "X0")
    # J0[e, i, d] = dX_i/dxi_d = sum_k X[e, k, i] dN_k/dxi_d
    jac = np.einsum("eki,kd->eid", corners, _DN_CENTROID)
    det = np.linalg.det(jac) if len(jac) else np.zeros(0)
    bad = np.flatnonzero(~(det > 0.0))
    if bad.size:
        raise ValueError(f"X0: {bad.size} element(s) with a non-positive centroid Jacobian, "
                         f"first {bad[0]} (det = {det[bad[0]]:.3e} cm3)")
    # B_k,j = sum_d dN_k/dxi_d (J0^-1)_dj
    return np.ascontiguousarray(np.einsum("kd,edj->ekj", _DN_CENTROID, np.linalg.inv(jac)))


def reference_volumes(X0: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Exact volumes of trilinear hexahedra; local.

    Computed here with the 2x2x2 Gauss rule (exact for det J) rather than by importing
    :func:`hybrid_fx.geometry.mesh.hex_volumes`, so that this kernel module needs no gmsh or
    DOLFINx; the unit tests check that both agree.

    Args:
        X0: Corner positions [cm], (n, 8, 3), DOLFINx order.

    Returns:
        (n,) signed volumes [cm3]; negative for an inverted element.
    """
    corners = _checked_corners(X0, "X0")
    jac = np.einsum("eki,gkd->egid", corners, _DN_GAUSS)
    return np.linalg.det(jac).sum(axis=1) / 8.0 if len(jac) else np.zeros(0)


def deformation_gradients(x: npt.ArrayLike, B: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """One-point deformation gradients F = sum_k x_k (x) B_k; local.

    Args:
        x: Current corner positions [cm], (n, 8, 3).
        B: Reference gradients from :func:`reference_gradients` [1/cm], (n, 8, 3).

    Returns:
        F: (n, 3, 3) [-].
    """
    return np.einsum("eki,ekj->eij", np.asarray(x, np.float64), np.asarray(B, np.float64))


@numba.njit(cache=True, error_model="numpy")
def _shear_kernel_range(lo, hi, x, B, V0, mu, d, Ep, active, energy, forces, S, F):
    """:func:`shear_kernel` over the elements [lo, hi); local."""
    f = np.empty((3, 3))
    c = np.empty((3, 3))
    ee = np.empty((3, 3))
    p = np.empty((3, 3))
    cof = np.empty((3, 3))
    for e in range(lo, hi):
        if not active[e]:
            continue  # a failed element carries nothing: skip all of its arithmetic
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(8):
                    s += x[e, k, i] * B[e, k, j]
                f[i, j] = s
        # Cofactors of F: det F and F^-T = cof / det without a general inverse.
        cof[0, 0] = f[1, 1] * f[2, 2] - f[1, 2] * f[2, 1]
        cof[0, 1] = f[1, 2] * f[2, 0] - f[1, 0] * f[2, 2]
        cof[0, 2] = f[1, 0] * f[2, 1] - f[1, 1] * f[2, 0]
        cof[1, 0] = f[0, 2] * f[2, 1] - f[0, 1] * f[2, 2]
        cof[1, 1] = f[0, 0] * f[2, 2] - f[0, 2] * f[2, 0]
        cof[1, 2] = f[0, 1] * f[2, 0] - f[0, 0] * f[2, 1]
        cof[2, 0] = f[0, 1] * f[1, 2] - f[0, 2] * f[1, 1]
        cof[2, 1] = f[0, 2] * f[1, 0] - f[0, 0] * f[1, 2]
        cof[2, 2] = f[0, 0] * f[1, 1] - f[0, 1] * f[1, 0]
        jac = f[0, 0] * cof[0, 0] + f[0, 1] * cof[0, 1] + f[0, 2] * cof[0, 2]
        if jac == 0.0:
            continue  # no isochoric part of a flat element: it contributes nothing
        for i in range(3):
            for j in range(3):
                F[e, i, j] = f[i, j]
        jm = (jac * jac) ** (-1.0 / 3.0)  # J^(-2/3), defined for inverted elements too
        for i in range(3):
            for j in range(i, 3):
                s = f[0, i] * f[0, j] + f[1, i] * f[1, j] + f[2, i] * f[2, j]
                c[i, j] = s
                c[j, i] = s
        coef = (1.0 - d[e]) * mu[e]
        u = 0.0
        sc = 0.0
        for i in range(3):
            for j in range(3):
                eb = 0.5 * (jm * c[i, j] - (1.0 if i == j else 0.0))
                ee[i, j] = eb - Ep[e, i, j]
                u += ee[i, j] * ee[i, j]
                S[e, i, j] = 2.0 * coef * ee[i, j]
                sc += ee[i, j] * c[i, j]
        energy[e] = coef * V0[e] * u
        # Sbar = 2 coef V0 Ee; dU/dF = J^(-2/3) [F Sbar - (Sbar:C)/3 F^-T]
        sbar = 2.0 * coef * V0[e]
        third = sc / 3.0 / jac
        for i in range(3):
            for j in range(3):
                fs = f[i, 0] * ee[0, j] + f[i, 1] * ee[1, j] + f[i, 2] * ee[2, j]
                p[i, j] = jm * sbar * (fs - third * cof[i, j])
        for k in range(8):
            for i in range(3):
                forces[e, k, i] = -(p[i, 0] * B[e, k, 0] + p[i, 1] * B[e, k, 1]
                                    + p[i, 2] * B[e, k, 2])


def shear_kernel(x, B, V0, mu, d, Ep, active, energy, forces, S, F):
    """Eq 12 energy, forces, stress and F of every active element; local, never raises.

    Writes energy (n,), forces (n, 8, 3), S (n, 3, 3) and F (n, 3, 3) in place; rows of
    inactive or degenerate (det F = 0) elements are left as they came (the wrapper zeros them).
    See :func:`shear_forces` for the arguments.
    """
    n = x.shape[0]
    nt = threads_for(n, MIN_ELEMENTS_PER_THREAD)
    if nt == 1:
        _shear_kernel_range(0, n, x, B, V0, mu, d, Ep, active, energy, forces, S, F)
    else:
        _shear_kernel_threads(nt, x, B, V0, mu, d, Ep, active, energy, forces, S, F)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _shear_kernel_threads(nt, x, B, V0, mu, d, Ep, active, energy, forces, S, F):
    n = x.shape[0]
    for t in numba.prange(nt):
        lo, hi = chunk(n, t, nt)
        _shear_kernel_range(lo, hi, x, B, V0, mu, d, Ep, active, energy, forces, S, F)


def shear_forces(
    *,
    x: npt.ArrayLike,
    B: npt.ArrayLike,
    V0: npt.ArrayLike,
    mu: npt.ArrayLike,
    d: npt.ArrayLike,
    Ep: npt.ArrayLike,
    active: npt.ArrayLike,
) -> tuple[npt.NDArray[np.float64], ...]:
    """Shear energy (eq 12, isochoric), corner forces, eq 19 stress and F per element; local.

    Args:
        x: Current corner positions [cm], (n, 8, 3), DOLFINx order.
        B: Reference gradients from :func:`reference_gradients` [1/cm], (n, 8, 3).
        V0: Reference volumes [cm3], (n,).
        mu: Shear moduli [Mbar], (n,).
        d: Deviatoric damage [-], (n,), in [0, 1].
        Ep: Plastic strain tensors [-], (n, 3, 3), symmetric.
        active: (n,) bool; False for failed elements, which contribute nothing and cost nothing.

    Returns:
        energy: (n,) U2 per element [Mbar cm3].
        forces: (n, 8, 3) -dU2/dx_k [Mbar cm2 = g cm/us^2].
        S: (n, 3, 3) eq 19 stress (1 - d) 2 mu Ee [Mbar].
        F: (n, 3, 3) one-point deformation gradient [-].
        Rows of inactive elements (and of flat ones, det F = 0) are all zero.
    """
    x = _checked_corners(x, "x")
    n = x.shape[0]
    B = _checked_corners(B, "B")
    V0, mu, d = (np.ascontiguousarray(a, dtype=np.float64) for a in (V0, mu, d))
    Ep = np.ascontiguousarray(Ep, dtype=np.float64)
    active = np.ascontiguousarray(active, dtype=np.bool_)
    for name, a, shape in (("B", B, (n, 8, 3)), ("V0", V0, (n,)), ("mu", mu, (n,)),
                           ("d", d, (n,)), ("Ep", Ep, (n, 3, 3)), ("active", active, (n,))):
        if a.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    energy = np.zeros(n)
    forces = np.zeros((n, 8, 3))
    S = np.zeros((n, 3, 3))
    F = np.zeros((n, 3, 3))
    shear_kernel(x, B, V0, mu, d, Ep, active, energy, forces, S, F)
    return energy, forces, S, F
