"""Deformation-gradient density on hand-made BCC arrays: no mesh, no communicator."""

import numpy as np
import pytest

from hybrid_fx.particles import deformation, kernels
from hybrid_fx.particles.neighbours import neighbour_pairs
from tests.unit.particles.test_kernels import BETA, RHO0, bcc_block


def bonds(pairs, n):
    """The reference bonds of a pair list whose n particles are all owned."""
    return deformation.reference_bonds(*pairs, size_local=n)


def _pairs(b):
    x0 = b["x"]
    pairs = neighbour_pairs(x0, cutoff=2.5 * b["h"].max(), num_owned=len(x0), kind=b["kind"],
                            key=b["key"], ref_keys=b["ref_keys"], ref_rest=b["ref_rest"])
    a_sum, count = np.zeros((len(x0), 3, 3)), np.zeros(len(x0), np.int64)
    deformation.bond_sums(bonds(pairs, len(x0)), x0, x0, a_sum, count, np.ones(len(x0)))
    imbalance = deformation.stencil_imbalance(*pairs, x0)
    return pairs, *deformation.stencil_inverse(a_sum, count, b["nhat"], imbalance)


def gradient_density(b, x, pairs=None):
    """(rho_eff, eq 4 density, usable, w rho_F, w (rho_F - rho0), F^-T) at positions x."""
    x0, n = b["x"], len(b["x"])
    (pairs, a_inv, usable) = _pairs(b) if pairs is None else pairs
    x = np.ascontiguousarray(x)
    rho_k, contact = b["rho0"].copy(), np.zeros(n)
    kernels.kernel_density(*pairs, x, b["rho0"], b["h"], b["nhat"], BETA, rho_k, contact)
    bsum, count = np.zeros((n, 3, 3)), np.zeros(n, np.int64)
    w = np.ones(n)
    deformation.bond_sums(bonds(pairs, n), x, x0, bsum, count, w)
    rho_f, weighted, excess, f_inv_t = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 3, 3))
    deformation.gradient_density(bsum, a_inv, usable, count, b["nhat"], w, b["rho0"], rho_k,
                                 rho_f, weighted, excess, f_inv_t)
    return rho_f, rho_k, usable, weighted, excess, f_inv_t


def test_surface_particles_keep_the_kernel_interior_ones_use_the_gradient():
    # A 3^3-cell block: corner particles on a body's face, edge or corner have neighbours on
    # one side only (imbalance 0.58 on a face; singular A on edges and corners); interior
    # corner particles and every centre particle have neighbours all round.
    b = bcc_block(3)
    _, _, usable, *_ = gradient_density(b, b["x"])
    x = b["x"]
    on_side = np.sum((np.isclose(x, 0.0) | np.isclose(x, 0.3)), axis=1)
    assert np.array_equal(usable, on_side == 0)
    imbalance = deformation.stencil_imbalance(*_pairs(b)[0], x)
    face = (on_side == 1) & (b["kind"] == 0)
    np.testing.assert_allclose(imbalance[face], 1 / np.sqrt(3), rtol=1e-12)
    np.testing.assert_allclose(imbalance[on_side == 0], 0.0, atol=1e-12)


def test_a_face_particle_sinking_into_its_neighbours_plane_keeps_a_finite_density():
    # The failure that made faces use eq 4: a face particle's own F would collapse (det F
    # -> 0) when it sinks to 90% of the way into the plane of its four neighbours.
    b = bcc_block(3)
    x = b["x"].copy()
    face = np.flatnonzero((b["kind"] == 0) & np.isclose(x[:, 2], 0.3)
                          & ~np.isclose(x[:, 0], 0.0) & ~np.isclose(x[:, 0], 0.3)
                          & ~np.isclose(x[:, 1], 0.0) & ~np.isclose(x[:, 1], 0.3))[0]
    x[face, 2] -= 0.9 * 0.05
    rho_f, rho_k, *_ = gradient_density(b, x)
    assert rho_f[face] == 0.0 and rho_k[face] < 3 * RHO0


@pytest.mark.parametrize("lam", [0.9, 0.7, 0.5])
def test_rho_is_exact_under_uniaxial_strain_where_eq_4_reads_low(lam):
    # Given compression by lambda along z, Then rho_F = rho0 / lambda to round-off for every
    # usable particle, and the eq 4 kernel reads the DESIGN.md prediction (3/(2+l^2))^(3/2).
    b = bcc_block(3)
    x = b["x"] * np.array([1.0, 1.0, lam])
    rho_f, rho_k, usable, *_ = gradient_density(b, x)
    np.testing.assert_allclose(rho_f[usable], RHO0 / lam, rtol=1e-12)
    interior = b["kind"] == 1
    np.testing.assert_allclose(rho_k[interior], RHO0 * (3 / (2 + lam**2)) ** 1.5, rtol=1e-12)
    assert np.all(rho_f[usable] > rho_k[usable])


def test_rotation_and_isochoric_shear_leave_rho_f_at_rho0():
    # det F = 1 for a rigid rotation and for simple shear: rho_F does not count (0), so the
    # density falls back to eq 4 (rho0 under the rotation).
    b = bcc_block(3)
    t = 0.4
    rot = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    rho_f, rho_k, *_ = gradient_density(b, b["x"] @ rot.T)
    assert np.all(rho_f == 0.0)
    np.testing.assert_allclose(rho_k, RHO0, rtol=1e-12)
    shear = np.array([[1, 0, 0.2], [0, 1, 0], [0, 0, 1]])
    rho_f, _, usable, *_ = gradient_density(b, b["x"] @ shear.T)
    assert usable.any() and np.all(rho_f == 0.0)


def test_uniform_compression_gives_rho0_over_lambda_cubed():
    b = bcc_block(3)
    lam = 0.8
    rho_f, rho_k, usable, *_ = gradient_density(b, lam * b["x"])
    # Both densities are exact here, so rho_F exceeds eq 4 only by round-off, if at all.
    np.testing.assert_allclose(np.maximum(rho_f, rho_k)[usable], RHO0 / lam**3, rtol=1e-12)


def assert_forces_are_the_gradient(energy, x, force, particles, step=1e-7):
    """force[k] == -dU/dx_k by central differences of energy(x) (step [cm]) to 1e-6."""
    for k in particles:
        for d in range(3):
            xp, xm = x.copy(), x.copy()
            xp[k, d] += step
            xm[k, d] -= step
            g = (energy(xp) - energy(xm)) / (2 * step)
            assert force[k, d] == pytest.approx(-g, rel=1e-6, abs=1e-6 * np.abs(force).max())


def _energy_and_forces(b, x, coef, pairs):
    """U = sum_i c_i rho_i (reference density, eq 4 or rho_eff) and -dU/dx from the kernels."""
    n = len(x)
    rho_f, rho_k, _, weighted, excess, f_inv_t = gradient_density(b, x, pairs)
    rho = np.where(rho_f > 0, rho_f, rho_k)
    a_inv = pairs[1]
    g = ((coef * weighted)[:, None, None] * (f_inv_t @ a_inv)).reshape(n, 9)
    force = np.zeros((n, 3))
    deformation.bond_forces(bonds(pairs[0], n), np.ascontiguousarray(x), b["x"], g,
                            coef * excess, np.zeros(n), np.zeros((n, 3)), force)
    a_ref = np.where(rho_f > 0, 0.0, coef)
    zeros = [np.zeros(n) for _ in range(4)]
    kernels.pair_forces(*pairs[0], np.ascontiguousarray(x), np.zeros((n, 3)), b["rho0"], b["h"],
                        b["nhat"], 0.0, coef, a_ref, np.ones(n), np.ones(n), np.ones(n),
                        np.ones(n), 0.0, 0.0, 0.0, np.ones(n), force, *zeros,
                        np.zeros(len(pairs[0][0])), np.zeros(n))
    return float(coef @ rho), force, rho_f


def test_forces_are_the_gradient_of_the_reference_density_with_stretched_bonds():
    # Given a block compressed 30% along z with one corner pulled out so that its bonds are
    # in the fade range (1.1 < r/r0 < 1.2) and some particles' rho_eff is weighted down,
    # When U = sum c_i rho_i is differenced, Then the kernels' forces match to 1e-6.
    rng = np.random.default_rng(5)
    b = bcc_block(2)
    pairs = _pairs(b)
    x = b["x"] * np.array([1.0, 1.0, 0.7]) + rng.normal(0, 2e-4, b["x"].shape)
    corner = 13  # the centre vertex of the 3^3 corner grid: 8 bonds
    x[corner] += np.array([0.0, 0.0, 0.03])
    coef = rng.uniform(0.5, 1.5, len(x))
    _, force, rho_f = _energy_and_forces(b, x, coef, pairs)
    w = np.ones(len(x))
    deformation.bond_sums(bonds(pairs[0], len(x)), np.ascontiguousarray(x), b["x"],
                          np.zeros((len(x), 3, 3)), np.zeros(len(x), np.int64), w)
    faded = (w > 0) & (w < 1) & (rho_f > 0)
    assert faded.any(), "no particle in the fade range"
    assert_forces_are_the_gradient(lambda y: _energy_and_forces(b, y, coef, pairs)[0], x, force,
                                   [corner, *np.flatnonzero(faded)[:3],
                                    *np.flatnonzero(b["kind"] == 1)[:2]])


def test_bond_forces_are_equal_and_opposite_and_torque_free():
    # Given a deformed block with random pressure factors a_i, Then the forces (eq 4 and
    # rho_eff terms) sum to zero and so do their moments about the origin.
    rng = np.random.default_rng(3)
    b = bcc_block(2)
    x0 = b["x"]
    n = len(x0)
    x = x0 @ np.diag([0.9, 0.95, 0.7]) + rng.normal(0, 1e-3, x0.shape)
    x[13] += np.array([0.0, 0.0, 0.03])  # bonds in the fade range: the central part acts
    coef = rng.uniform(1e-5, 1e-4, n)
    _, force, rho_f = _energy_and_forces(b, x, coef, _pairs(b))
    assert np.count_nonzero(rho_f) > 0
    scale = np.abs(force).sum()
    assert scale > 0
    np.testing.assert_allclose(force.sum(axis=0), 0.0, atol=1e-14 * scale)
    np.testing.assert_allclose(np.cross(x, force).sum(axis=0), 0.0, atol=1e-13 * scale)
