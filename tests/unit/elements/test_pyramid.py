"""The six pyramids of a hexahedron and eq 11 tension on hand-made corners: no mesh, no MPI."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hybrid_fx.elements import hexahedron as hx
from hybrid_fx.elements import pyramid as py
from tests.conftest import one_and_three_threads

KAPPA = 0.7832  # aluminium bulk modulus [Mbar], Appendix B
UNIT = hx.CORNERS[None].copy()
SIGNS = 2.0 * hx.CORNERS - 1.0


def distorted(n, seed=0, amp=0.1):
    rng = np.random.default_rng(seed)
    return UNIT + amp * rng.standard_normal((n, 8, 3))


def faceted_volume(x):
    """Volume enclosed by the 24 triangles (face centroid, edge), by the divergence theorem."""
    total = np.zeros(len(x))
    for face in py.FACES:
        c = x[:, face]
        g = c.mean(axis=1)
        for i in range(4):
            total += np.einsum("ei,ei->e", g, np.cross(c[:, i], c[:, (i + 1) % 4])) / 6.0
    return total


def tension(x, xc, V0p, D=None, active=None):
    n = len(x)
    return py.tension_forces(
        x=x, xc=xc, V0p=V0p, kappa=np.full(n, KAPPA), D=np.zeros(n) if D is None else D,
        active=np.ones(n, bool) if active is None else active)


def test_faces_are_outward_and_pyramids_fill_the_hexahedron():
    # Given the unit cube, Then each pyramid is 1/6 (round-off).
    np.testing.assert_allclose(py.reference_pyramid_volumes(UNIT, UNIT.mean(axis=1)), 1 / 6,
                               rtol=1e-15)
    # Given distorted hexahedra with warped faces and an off-centre apex, Then all 24 pyramids
    # ... are positive and sum to the faceted volume (independent divergence-theorem formula),
    # which for this faceting also equals the exact trilinear volume (both to round-off).
    X0 = distorted(40, seed=1)
    apex = X0.mean(axis=1) + 0.05 * np.random.default_rng(2).standard_normal((40, 3))
    v = py.reference_pyramid_volumes(X0, apex)
    assert (v > 0).all()
    np.testing.assert_allclose(v.sum(axis=1), faceted_volume(X0), rtol=1e-13)
    np.testing.assert_allclose(v.sum(axis=1), hx.reference_volumes(X0), rtol=1e-13)


def test_each_face_normal_points_out_of_the_cell():
    # Right-hand normal of each cycle on the unit cube: -x, +x, -y, +y, -z, +z.
    expected = [[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]]
    for face, n in zip(py.FACES, expected, strict=True):
        c = hx.CORNERS[face]
        np.testing.assert_allclose(np.cross(c[1] - c[0], c[2] - c[1]), n)


def test_centre_outside_the_cell_is_refused():
    with pytest.raises(ValueError, match="non-positive"):
        py.reference_pyramid_volumes(UNIT, np.array([[1.5, 0.5, 0.5]]))


def test_forces_are_minus_the_energy_gradient():
    # Given distorted elements stretched so that some (not all) pyramids have J > 1,
    # When corner and centre coordinates are perturbed by +-h, Then central differences of U1
    # equal -force (tolerance 1e-7 of the largest force: truncation O(h^2) and round-off
    # eps U/h are ~1e-12 relative; no J sits within h of the kink at J = 1).
    n = 8
    rng = np.random.default_rng(3)
    X0 = distorted(n, seed=4)
    Xc = X0.mean(axis=1)
    V0p = py.reference_pyramid_volumes(X0, Xc)
    Fa = 1.03 * np.eye(3) + 0.08 * rng.standard_normal((n, 3, 3))
    x = np.einsum("eij,ekj->eki", Fa, X0) + 0.03 * rng.standard_normal((n, 8, 3))
    xc = np.einsum("eij,ej->ei", Fa, Xc) + 0.03 * rng.standard_normal((n, 3))
    D = rng.uniform(0, 0.7, n)
    energy, fcorner, fcentre, J = tension(x, xc, V0p, D=D)
    assert (J > 1).any() and (J < 1).any()
    assert np.abs(J - 1).min() > 1e-5
    h = 1e-7
    fd = np.zeros_like(fcorner)
    fdc = np.zeros_like(fcentre)
    for k in range(8):
        for i in range(3):
            xp, xm = x.copy(), x.copy()
            xp[:, k, i] += h
            xm[:, k, i] -= h
            fd[:, k, i] = -(tension(xp, xc, V0p, D)[0] - tension(xm, xc, V0p, D)[0]) / (2 * h)
    for i in range(3):
        cp, cm = xc.copy(), xc.copy()
        cp[:, i] += h
        cm[:, i] -= h
        fdc[:, i] = -(tension(x, cp, V0p, D)[0] - tension(x, cm, V0p, D)[0]) / (2 * h)
    scale = np.abs(fcorner).max()
    assert scale > 1e-3
    np.testing.assert_allclose(fcorner, fd, atol=1e-7 * scale)
    np.testing.assert_allclose(fcentre, fdc, atol=1e-7 * scale)
    # Forces of the nine particles balance (translation invariance).
    np.testing.assert_allclose(fcorner.sum(axis=1) + fcentre, 0.0, atol=1e-13)


@pytest.mark.parametrize("lam", [1.01, 1.1, 1.3])
def test_uniform_dilation_energy_is_analytic(lam):
    # Given every particle of distorted elements scaled by lambda, Then every J = lambda^3 and
    # U1 = 6 (1/2) V0p kappa (J - 1)^2 summed over the pyramids, to round-off.
    X0 = distorted(5, seed=5)
    Xc = X0.mean(axis=1)
    V0p = py.reference_pyramid_volumes(X0, Xc)
    energy, _, _, J = tension(lam * X0, lam * Xc, V0p)
    np.testing.assert_allclose(J, lam**3, rtol=1e-13)
    np.testing.assert_allclose(energy, 0.5 * V0p.sum(axis=1) * KAPPA * (lam**3 - 1) ** 2,
                               rtol=1e-12)
    # And on the cube each pyramid holds 1/6: 6 * 1/2 * (1/6) kappa (J - 1)^2.
    e_cube = tension(lam * UNIT, lam * UNIT.mean(axis=1), np.full((1, 6), 1 / 6))[0]
    np.testing.assert_allclose(e_cube, 6 * 0.5 / 6 * KAPPA * (lam**3 - 1) ** 2, rtol=1e-12)
    # And the element's mean tensile pressure is kappa (J - 1), reduced by the damage.
    P = py.mean_tensile_pressure(J=J, V0p=V0p, kappa=np.full(5, KAPPA), D=np.full(5, 0.25))
    np.testing.assert_allclose(P, 0.75 * KAPPA * (lam**3 - 1), rtol=1e-12)


def test_mean_tensile_pressure_is_the_formula_to_the_bit():
    rng = np.random.default_rng(11)
    J = rng.uniform(0.7, 1.4, (500, 6))
    J[0, 2] = np.nan
    V0p, kappa, D = rng.uniform(0.1, 1.0, (500, 6)), rng.uniform(0.5, 0.8, 500), rng.random(500)
    mean = (V0p * np.maximum(J - 1.0, 0.0)).sum(axis=-1) / V0p.sum(axis=-1)
    P = py.mean_tensile_pressure(J=J, V0p=V0p, kappa=kappa, D=D)
    np.testing.assert_array_equal(P, (1.0 - D) * kappa * mean)
    assert np.isnan(P[0]) and np.all(P[1:] >= 0.0)


def test_compression_and_rigid_motion_carry_no_tension():
    X0 = distorted(5, seed=6)
    Xc = X0.mean(axis=1)
    V0p = py.reference_pyramid_volumes(X0, Xc)
    energy, fcorner, fcentre, J = tension(0.9 * X0, 0.9 * Xc, V0p)
    assert not energy.any() and not fcorner.any() and not fcentre.any()
    R = Rotation.from_rotvec([1.0, 0.3, -0.5]).as_matrix()
    energy, fcorner, _, J = tension(X0 @ R.T + 2.0, Xc @ R.T + 2.0, V0p)
    np.testing.assert_allclose(J, 1.0, atol=1e-13)
    np.testing.assert_allclose(fcorner, 0.0, atol=1e-12)  # J - 1 at round-off only


def test_damage_and_failure_remove_the_tension():
    X0 = distorted(3, seed=7)
    Xc = X0.mean(axis=1)
    V0p = py.reference_pyramid_volumes(X0, Xc)
    e0 = tension(1.1 * X0, 1.1 * Xc, V0p)[0]
    energy, fcorner, fcentre, J = tension(1.1 * X0, 1.1 * Xc, V0p, D=np.array([0.5, 1.0, 0.0]),
                                          active=np.array([True, True, False]))
    np.testing.assert_allclose(energy, [0.5 * e0[0], 0.0, 0.0], rtol=1e-14)
    assert not fcorner[2].any() and not J[2].any()


@pytest.mark.parametrize("pattern,axis", [((0, 1), 0), ((0, 1), 1), ((1, 2), 1),
                                          ((1, 2), 2), ((0, 2), 0), ((0, 2), 2)])
def test_hourglass_mode_is_resisted_by_the_pyramids(pattern, axis):
    # Given a single cube with its centre particle at the centroid and the "keystone" hourglass
    # mode u_axis = a s_i s_j (pattern (i, j) containing the axis), which the one-point shear
    # does not see (test_hexahedron), Then one face widens to 1 + 2a and its pyramid has
    # J = 1 + 2a: U1 = 1/2 kappa (1/6) (2a)^2 = kappa a^2 / 3 > 0, exactly.
    a = 0.01
    x = UNIT.copy()
    x[0, :, axis] += a * np.prod(SIGNS[:, list(pattern)], axis=1)
    np.testing.assert_allclose(x.mean(axis=1), UNIT.mean(axis=1))  # the centroid stays put
    energy, fcorner, _, J = tension(x, UNIT.mean(axis=1), np.full((1, 6), 1 / 6))
    assert np.isclose(J.max(), 1 + 2 * a, rtol=1e-14) and np.isclose(J.min(), 1 - 2 * a)
    np.testing.assert_allclose(energy, KAPPA * a**2 / 3, rtol=1e-12)
    # The tension force opposes the mode (restoring): its work along the mode is negative.
    mode = x - UNIT
    assert np.sum(fcorner * mode) < 0


@pytest.mark.parametrize("pattern,axis", [((0, 1), 2), ((1, 2), 0), ((0, 2), 1),
                                          ((0, 1, 2), 0), ((0, 1, 2), 1), ((0, 1, 2), 2)])
def test_other_hourglass_modes_leave_the_pyramids_unchanged_but_shorten_bonds(pattern, axis):
    # Given the warping (s_i s_j along the third axis) and twist (s0 s1 s2) hourglass modes,
    # Then every pyramid keeps its volume exactly (U1 = 0: face warps cancel in the
    # centroid faceting), and what resists them is the particles' kernel density: some
    # corner-centre reference bond shortens at first order, by a/sqrt(3).
    a = 0.01
    x = UNIT.copy()
    x[0, :, axis] += a * np.prod(SIGNS[:, list(pattern)], axis=1)
    xc = UNIT.mean(axis=1)
    energy, _, _, J = tension(x, xc, np.full((1, 6), 1 / 6))
    np.testing.assert_allclose(J, 1.0, atol=1e-14)
    assert energy[0] < 1e-28  # (J - 1) at round-off only
    rest = np.sqrt(3) / 2
    shortest = np.linalg.norm(x[0] - xc[0], axis=1).min()
    np.testing.assert_allclose(rest - shortest, a / np.sqrt(3), rtol=0.01)  # O(a) relative


def test_keystone_hourglass_with_a_relocated_centre_is_only_resisted_at_second_order():
    # Given the keystone mode u_x = a s0 s1 and the centre particle moved by a along y (its
    # own degree of freedom), Then the pyramid Jacobians and the 8 corner-centre bond lengths
    # are all stationary to first order: J - 1 and the bond changes are O(a^2), not O(a).
    # A single hex with its centre is therefore resisted in this mode only nonlinearly
    # (energy O(a^4)); the report's claim holds with the centre held at the centroid.
    for a in (1e-2, 1e-3):
        x = UNIT.copy()
        x[0, :, 0] += a * SIGNS[:, 0] * SIGNS[:, 1]
        xc = UNIT.mean(axis=1) + np.array([[0.0, a, 0.0]])
        _, _, _, J = tension(x, xc, np.full((1, 6), 1 / 6))
        bonds = np.linalg.norm(x[0] - xc[0], axis=1) - np.sqrt(3) / 2
        assert np.abs(J - 1).max() < 5 * a**2  # 4 a^2 exactly at the widened face
        assert np.abs(bonds).max() < 2 * a**2


def test_threaded_tension_kernel_writes_what_one_thread_writes():
    # Given 50 stretched, distorted elements (some damaged, some failed), When the kernel runs
    # on three element ranges at once, Then every output row equals one thread's exactly.
    n = 50
    X0 = distorted(n, seed=1)
    V0p = py.reference_pyramid_volumes(X0, X0.mean(axis=1))
    x = 1.05 * distorted(n, seed=2, amp=0.05)
    rng = np.random.default_rng(4)
    args = (x, x.mean(axis=1), V0p, np.full(n, KAPPA), rng.uniform(0, 0.5, n),
            rng.random(n) > 0.2)

    one, three = one_and_three_threads(
        py._tension_kernel_range, py._tension_kernel_threads, n, args,
        lambda: (np.zeros(n), np.zeros((n, 8, 3)), np.zeros((n, 3)), np.zeros((n, 6))))
    assert np.abs(one[1]).sum() > 0
    for p, q in zip(one, three, strict=True):
        np.testing.assert_array_equal(q, p)
