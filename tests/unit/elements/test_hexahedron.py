"""Hexahedron kinematics and eq 12 shear energy on hand-made corners: no mesh, no MPI."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hybrid_fx.elements import hexahedron as hx
from tests.conftest import one_and_three_threads

MU = 0.271  # aluminium shear modulus [Mbar], Appendix B
UNIT = hx.CORNERS[None].copy()  # the reference cube [0, 1]^3 cm
SIGNS = 2.0 * hx.CORNERS - 1.0


def distorted(n, seed=0, amp=0.1):
    rng = np.random.default_rng(seed)
    return 0.2 * UNIT + 0.2 * amp * rng.standard_normal((n, 8, 3))  # 2 mm cells


def shear(x, X0, Ep=None, d=None, mu=MU, active=None):
    n = len(x)
    return hx.shear_forces(
        x=x, B=hx.reference_gradients(X0), V0=hx.reference_volumes(X0), mu=np.full(n, mu),
        d=np.zeros(n) if d is None else d, Ep=np.zeros((n, 3, 3)) if Ep is None else Ep,
        active=np.ones(n, bool) if active is None else active)


def test_reference_gradients_reproduce_affine_fields_and_volumes_are_exact():
    # Given distorted hexahedra, When F is computed on the reference corners themselves,
    # Then F = I and sum_k B_k = 0 (round-off); the volumes match geometry.mesh's own rule.
    X0 = distorted(50)
    B = hx.reference_gradients(X0)
    np.testing.assert_allclose(hx.deformation_gradients(X0, B), np.broadcast_to(np.eye(3),
                               (50, 3, 3)), atol=1e-13)
    np.testing.assert_allclose(B.sum(axis=1), 0.0, atol=1e-12)
    from hybrid_fx.geometry.mesh import hex_volumes
    np.testing.assert_allclose(hx.reference_volumes(X0), hex_volumes(X0), rtol=1e-13)
    np.testing.assert_allclose(hx.reference_volumes(UNIT), [1.0], rtol=1e-15)


def test_inverted_reference_element_is_refused():
    X0 = UNIT[:, [1, 0, 3, 2, 5, 4, 7, 6]]  # mirrored in x: negative Jacobian
    with pytest.raises(ValueError, match="non-positive"):
        hx.reference_gradients(X0)


def test_forces_are_minus_the_energy_gradient():
    # Given random distorted elements, a random large deformation, a nonzero plastic strain and
    # damage, When every corner coordinate is perturbed by +-h, Then the central-difference
    # slope of U2 equals -force. Tolerance 1e-7 of the largest force: truncation O(h^2) ~1e-12
    # and round-off eps U / h ~ 1e-13 relative are both far below it.
    n = 6
    rng = np.random.default_rng(1)
    X0 = distorted(n, seed=2)
    Fa = np.eye(3) + 0.15 * rng.standard_normal((n, 3, 3))
    x = np.einsum("eij,ekj->eki", Fa, X0) + 0.01 * rng.standard_normal((n, 8, 3))
    Ep = 0.01 * rng.standard_normal((n, 3, 3))
    Ep = Ep + Ep.transpose(0, 2, 1)
    d = rng.uniform(0.0, 0.8, n)
    _, forces, _, _ = shear(x, X0, Ep=Ep, d=d)
    h = 1e-7
    fd = np.zeros_like(forces)
    for k in range(8):
        for i in range(3):
            xp, xm = x.copy(), x.copy()
            xp[:, k, i] += h
            xm[:, k, i] -= h
            fd[:, k, i] = -(shear(xp, X0, Ep=Ep, d=d)[0] - shear(xm, X0, Ep=Ep, d=d)[0]) / (2 * h)
    assert np.abs(forces).max() > 1e-3  # a real test: the forces are not all ~0
    np.testing.assert_allclose(forces, fd, atol=1e-7 * np.abs(forces).max())
    # Internal forces of one element balance (translation invariance).
    np.testing.assert_allclose(forces.sum(axis=1), 0.0, atol=1e-14)


def test_rigid_motion_gives_no_energy_and_no_force():
    # Given distorted elements moved by a large rotation and a translation,
    # Then U2 = 0 and the forces vanish (tolerances: round-off of O(1) cm coordinates).
    X0 = distorted(20, seed=3)
    R = Rotation.from_rotvec([0.4, -1.1, 0.7]).as_matrix()
    x = X0 @ R.T + np.array([3.0, -2.0, 5.0])
    energy, forces, S, F = shear(x, X0)
    np.testing.assert_allclose(energy, 0.0, atol=1e-16)
    np.testing.assert_allclose(forces, 0.0, atol=1e-12)
    np.testing.assert_allclose(F, np.broadcast_to(R, F.shape), atol=1e-12)


def test_uniform_dilation_is_isochoric_free():
    # Given every corner scaled by lambda = 1.2 (20% stretch, J = 1.728),
    # Then the isochoric shear energy is zero (the hex adds no bulk stiffness).
    X0 = distorted(10, seed=4)
    energy, forces, S, _ = shear(1.2 * X0, X0)
    np.testing.assert_allclose(energy, 0.0, atol=1e-18)
    np.testing.assert_allclose(forces, 0.0, atol=1e-13)
    np.testing.assert_allclose(S, 0.0, atol=1e-15)


def test_uniaxial_small_strain_stress_is_twice_mu_times_deviatoric_strain():
    # Given x stretched by lambda = 1 + 1e-4 (uniaxial strain eps = diag(1e-4, 0, 0)),
    # Then S = 2 mu dev(eps) = 2 mu eps (2/3, -1/3, -1/3) to 1e-3 relative (the neglected
    # terms are O(eps) = 1e-4 relative).
    eps = 1e-4
    x = UNIT.copy()
    x[..., 0] *= 1.0 + eps
    _, _, S, _ = shear(x, UNIT)
    expected = 2 * MU * eps * np.diag([2 / 3, -1 / 3, -1 / 3])
    np.testing.assert_allclose(S[0], expected, rtol=1e-3, atol=1e-3 * np.abs(expected).max())


def test_simple_shear_stress_is_mu_gamma():
    # Given simple shear x += gamma y with gamma = 1e-4 on a distorted element,
    # Then S_xy = mu gamma to 1e-3 (higher-order terms are O(gamma) relative).
    gamma = 1e-4
    X0 = distorted(1, seed=5)
    x = X0.copy()
    x[..., 0] += gamma * X0[..., 1]
    energy, _, S, _ = shear(x, X0)
    np.testing.assert_allclose(S[0, 0, 1], MU * gamma, rtol=1e-3)
    np.testing.assert_allclose(S[0, 1, 0], MU * gamma, rtol=1e-3)
    # And the energy is mu gamma^2 / 2 per unit volume (Ee_xy = Ee_yx = gamma / 2).
    np.testing.assert_allclose(energy[0], hx.reference_volumes(X0)[0] * MU * gamma**2 / 2,
                               rtol=1e-3)


def test_plastic_strain_shifts_the_stress_free_state():
    # Given Ep equal to the element's isochoric Green strain, Then the element is stress free.
    X0 = UNIT
    x = UNIT.copy()
    x[..., 0] += 0.05 * UNIT[..., 1]
    _, _, _, F = shear(x, X0)
    C = F[0].T @ F[0]
    Ebar = 0.5 * (np.linalg.det(F[0]) ** (-2 / 3) * C - np.eye(3))
    energy, forces, S, _ = shear(x, X0, Ep=Ebar[None])
    np.testing.assert_allclose(energy, 0.0, atol=1e-18)
    np.testing.assert_allclose(forces, 0.0, atol=1e-14)


@pytest.mark.parametrize("pattern", [(0, 1), (1, 2), (0, 2), (0, 1, 2)])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_one_point_shear_does_not_see_hourglass_modes(pattern, axis):
    # Given an hourglass field u_axis = a prod_{d in pattern} s_d (s = +-1 corner signs),
    # Then the centroid F is I and U2 = 0 up to round-off (1 + 0.01 is not exact in binary;
    # a real coupling would give F - I ~ 1e-2): the one-point hex has no hourglass
    # stiffness (the pyramids and the kernel density must supply it, see test_pyramid).
    x = UNIT.copy()
    x[0, :, axis] += 0.01 * np.prod(SIGNS[:, list(pattern)], axis=1)
    energy, forces, _, F = shear(x, UNIT)
    np.testing.assert_allclose(F[0], np.eye(3), atol=1e-15)
    assert energy[0] < 1e-30
    np.testing.assert_allclose(forces, 0.0, atol=1e-15)


def test_inactive_elements_contribute_nothing():
    X0 = distorted(3, seed=6)
    x = 1.1 * X0
    x[..., 0] += 0.05 * X0[..., 2]
    active = np.array([True, False, True])
    energy, forces, S, F = shear(x, X0, active=active)
    assert energy[0] > 0 and energy[2] > 0
    assert energy[1] == 0 and not forces[1].any() and not S[1].any() and not F[1].any()


def test_inverted_current_element_is_its_mirror_image():
    # Given a mirrored (J < 0) deformation, Then the energy is finite and equals that of the
    # unmirrored state (the energy depends on C = F^T F only).
    X0 = UNIT
    x = UNIT.copy()
    x[..., 1] += 0.05 * UNIT[..., 0]
    mirrored = x * np.array([-1.0, 1.0, 1.0])
    e1 = shear(x, X0)[0]
    e2, forces, _, _ = shear(mirrored, X0)
    np.testing.assert_allclose(e2, e1, rtol=1e-12)
    assert np.isfinite(forces).all()


def test_threaded_shear_kernel_writes_what_one_thread_writes():
    # Given 50 distorted, partly plastic, partly failed elements, When the kernel runs on
    # three element ranges at once, Then every output row equals one thread's exactly (each
    # element's arithmetic is its own).
    n = 50
    X0 = distorted(n, seed=1)
    x = distorted(n, seed=2) * 1.02
    rng = np.random.default_rng(3)
    args = (x, hx.reference_gradients(X0), hx.reference_volumes(X0), np.full(n, MU),
            rng.uniform(0, 0.5, n), 0.01 * rng.standard_normal((n, 3, 3)), rng.random(n) > 0.2)

    one, three = one_and_three_threads(
        hx._shear_kernel_range, hx._shear_kernel_threads, n, args,
        lambda: (np.zeros(n), np.zeros((n, 8, 3)), np.zeros((n, 3, 3)), np.zeros((n, 3, 3))))
    assert np.abs(one[1]).sum() > 0
    for p, q in zip(one, three, strict=True):
        np.testing.assert_array_equal(q, p)
