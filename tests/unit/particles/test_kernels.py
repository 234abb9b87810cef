"""Pair kernels on hand-made arrays: no mesh, no communicator."""

import numpy as np
import pytest

from hybrid_fx.particles import kernels
from hybrid_fx.particles.lattice import CENTRE, CORNER
from hybrid_fx.particles.neighbours import neighbour_pairs
from tests.conftest import one_and_three_threads

RHO0 = 2.7
BETA = 3.0 / 8.0


def bcc_block(n, a=0.1):
    """A BCC block of n^3 cells: arrays as the lattice builder makes them."""
    g = np.arange(n + 1) * a
    corners = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    c = (np.arange(n) + 0.5) * a
    centres = np.stack(np.meshgrid(c, c, c, indexing="ij"), -1).reshape(-1, 3)
    x = np.vstack([corners, centres])
    nv, nc = len(corners), len(centres)
    key = np.arange(nv + nc, dtype=np.int64)
    kind = np.r_[np.full(nv, CORNER), np.full(nc, CENTRE)].astype(np.int32)
    ref_keys = np.full((nv + nc, 8), -1, np.int64)
    ref_rest = np.zeros((nv + nc, 8))
    nhat = np.zeros(nv + nc)
    idx = lambda i, j, k: (i * (n + 1) + j) * (n + 1) + k  # noqa: E731
    for ci, (i, j, k) in enumerate(np.ndindex(n, n, n)):
        cs = [idx(i + di, j + dj, k + dk) for di in (0, 1) for dj in (0, 1) for dk in (0, 1)]
        ref_keys[nv + ci] = cs
        ref_rest[nv + ci] = np.sqrt(3) / 2 * a
        nhat[cs] += 1
    nhat[nv:] = 8
    h = np.full(nv + nc, np.sqrt(3) / 4 * a)  # 2 h = rest distance of reference pairs
    return dict(x=x, kind=kind, key=key, ref_keys=ref_keys, ref_rest=ref_rest, nhat=nhat, h=h,
                rho0=np.full(nv + nc, RHO0))


def density(b, x):
    pi, pj, r0 = neighbour_pairs(x, cutoff=2.5 * b["h"].max(), num_owned=len(x),
                                 kind=b["kind"], key=b["key"], ref_keys=b["ref_keys"],
                                 ref_rest=b["ref_rest"])
    rho, contact = b["rho0"].copy(), np.zeros(len(x))
    kernels.kernel_density(pi, pj, r0, np.ascontiguousarray(x), b["rho0"], b["h"], b["nhat"],
                           BETA, rho, contact)
    return rho + contact, (pi, pj, r0)


def jittered_block(cells, seed):
    """A BCC block compressed to 0.85 and jittered, random velocities: (b, x, v, rng)."""
    rng = np.random.default_rng(seed)
    b = bcc_block(cells)
    x = 0.85 * b["x"] + rng.normal(0, 0.003, b["x"].shape)
    return b, x, rng.normal(0, 0.1, x.shape), rng


def viscous_block(seed):
    """Approaching particles with viscosity only (a = 0), through :func:`kernels.pair_forces`.

    Returns pi, pj, each pair's viscous coefficient, the damping, v, mass, the viscous
    forces and the dissipation.
    """
    b, x, v, rng = jittered_block(3, seed=seed)
    n = len(x)
    _, (pi, pj, r0) = density(b, x)
    mass = rng.uniform(0.5e-3, 1.5e-3, n)
    force, diss, heat, closing, damping = np.zeros((n, 3)), *(np.zeros(n) for _ in range(4))
    coef = np.zeros(len(pi))
    kernels.pair_forces(pi, pj, r0, x, v, b["rho0"], b["h"], b["nhat"], BETA, np.zeros(n),
                        np.zeros(n), mass, np.full(n, 0.5), np.ones(n), np.full(n, 0.009),
                        0.5, 1.0, 0.0, np.ones(n), force, diss, heat, closing, damping, coef,
                        np.zeros(n))
    return pi, pj, coef, damping, v, mass, force, diss


def test_density_is_exactly_rho0_at_rest():
    # Given a BCC block at rest, Then every particle has rho0 (eq 5 is silent: next lattice
    # neighbours are 2/sqrt(3) times further than the eq 5 support).
    b = bcc_block(3)
    rho, (pi, pj, r0) = density(b, b["x"])
    assert np.array_equal(rho, b["rho0"])
    assert np.count_nonzero(r0) == 8 * 27  # every reference pair found, no other tagged


@pytest.mark.parametrize("lam", [0.99, 0.95, 0.9, 0.87])
def test_density_is_exact_under_uniform_compression(lam):
    # Given every distance scaled by lambda (above 0.866, where eq 5 wakes up),
    # Then rho = rho0 / lambda^3 for every particle, surface ones included, to round-off.
    b = bcc_block(3)
    rho, _ = density(b, lam * b["x"])
    np.testing.assert_allclose(rho, RHO0 / lam**3, rtol=1e-13)


def test_uniaxial_strain_density_follows_the_bond_length_formula():
    # DESIGN.md section 5: along a cube axis every reference bond shortens by
    # sqrt((2 + lam^2)/3), so an interior particle reads rho0 (3/(2 + lam^2))^(3/2).
    b = bcc_block(4)
    lam = 0.9
    x = b["x"].copy()
    x[:, 2] *= lam
    rho, _ = density(b, x)
    inner = np.all((b["x"] > 0.05) & (b["x"] < 0.35), axis=1)
    np.testing.assert_allclose(rho[inner], RHO0 * (3 / (2 + lam**2)) ** 1.5, rtol=1e-13)


def test_contact_kernel_between_bodies_is_linear_in_gap():
    # Given two lone particles of different bodies inside each other's support (no reference
    # pair), Then each gains rho0 * beta * (1 - r / 2h).
    x = np.array([[0.0, 0, 0], [0.03, 0, 0]])
    b = dict(kind=np.zeros(2, np.int32), key=np.arange(2, dtype=np.int64),
             ref_keys=np.full((2, 8), -1, np.int64), ref_rest=np.zeros((2, 8)),
             nhat=np.ones(2), h=np.array([0.02, 0.025]), rho0=np.array([2.7, 8.0]))
    rho, _ = density(b, x)
    assert rho[0] == pytest.approx(2.7 + 8.0 * BETA * (1 - 0.03 / 0.05))
    assert rho[1] == pytest.approx(8.0 + 2.7 * BETA * (1 - 0.03 / 0.04))


@pytest.mark.parametrize("gamma", [0.0, 3.0, 30.0])
def test_stiffened_contact_kernel_starts_like_eq_5_and_its_slope_is_its_derivative(gamma):
    # g(1) = 0 and g'(1) = -1 for every gamma (first touch as the printed eq 5); g' is the
    # derivative of g (central differences); g and -g' grow as the pair closes, and with
    # gamma > 0 without bound.
    q = np.linspace(0.05, 1.0, 96)
    g, dg = np.array([kernels.contact_shape(float(v), gamma) for v in q]).T
    assert g[-1] == 0.0 and dg[-1] == -1.0
    e = 1e-6
    fd = [(kernels.contact_shape(float(v) + e, gamma)[0]
           - kernels.contact_shape(float(v) - e, gamma)[0]) / (2 * e) for v in q[:-1]]
    np.testing.assert_allclose(dg[:-1], fd, rtol=1e-6)
    assert np.all(np.diff(g) < 0) and np.all(np.diff(-dg) <= 0)
    if gamma == 0.0:
        np.testing.assert_array_equal(g, 1.0 - q)
    else:
        assert -dg[0] > gamma * 10  # (1/q - 1)/q^2 = 380 at q = 0.05


def test_stiffened_contact_kernel_between_bodies():
    # Two lone particles of different bodies inside each other's support gain
    # rho0_j beta g(r / 2 h_j), g the stiffened kernel.
    x = np.array([[0.0, 0, 0], [0.03, 0, 0]])
    b = dict(kind=np.zeros(2, np.int32), key=np.arange(2, dtype=np.int64),
             ref_keys=np.full((2, 8), -1, np.int64), ref_rest=np.zeros((2, 8)),
             nhat=np.ones(2), h=np.array([0.02, 0.025]), rho0=np.array([2.7, 8.0]))
    _, (pi, pj, r0) = density(b, x)
    rho, contact = b["rho0"].copy(), np.zeros(2)
    kernels.kernel_density(pi, pj, r0, x, b["rho0"], b["h"], b["nhat"], BETA, rho, contact,
                           stiffening=4.0)
    for i, j in ((0, 1), (1, 0)):
        q = 0.03 / (2 * b["h"][j])
        g = (1 - q) + 2.0 * (1 / q - 1) ** 2
        assert contact[i] == pytest.approx(b["rho0"][j] * BETA * g, rel=1e-14)


def test_eq_5_pairs_take_the_contact_linear_viscosity_and_bonds_the_other():
    # Given a compressed reference bond (r0 > 0) and an eq 5 pair (r0 = 0), both closing at
    # 0.05 cm/us, no quadratic term, When the pair forces run with c_l 0.05 for bonds and
    # 0.25 for contacts, Then each pair's coefficient is m c_l c / h with its own c_l (and
    # visc_linear_contact left out means one c_l for both).
    h = np.full(4, 0.02)
    x = np.array([[0.0, 0, 0], [0.03, 0, 0], [1.0, 0, 0], [1.03, 0, 0]])
    v = np.zeros((4, 3))
    v[0::2, 0], v[1::2, 0] = 0.025, -0.025
    pi, pj, r0 = np.array([0, 2], np.int32), np.array([1, 3], np.int32), np.array([0.035, 0.0])
    n, m, c = 4, 1e-3, 0.5
    for visc_linear_contact, expected in ((0.25, [0.05, 0.25]), (None, [0.05, 0.05])):
        force, diss, heat, closing, damping, touching = (np.zeros((n, 3)),
                                                         *(np.zeros(n) for _ in range(5)))
        coef = np.zeros(2)
        kernels.pair_forces(pi, pj, r0, x, v, np.full(n, RHO0), h, np.ones(n), BETA,
                            np.full(n, 1e-4), np.full(n, 1e-4), np.full(n, m), np.full(n, c),
                            np.ones(n), np.full(n, 0.009), 0.05, 0.0, 0.0, np.full(n, 0.05),
                            force, diss, heat, closing, damping, coef, touching,
                            visc_linear_contact=visc_linear_contact)
        np.testing.assert_allclose(coef, m / 0.02 * c * np.array(expected), rtol=1e-14)


def test_only_pairs_that_carry_a_force_mark_their_particles_as_touching():
    # Given a contact pair inside eq 5's support (0, 1), one approaching from just outside it
    # but within the kernel reach (2, 3), and a lone particle (4), all hot (large sound
    # speed), When the pair forces run, Then only 0 and 1 are touching; 2 and 3 still see
    # each other's approach (closing), so their wave bound is l / (K w) (K the closing
    # weight) and the lone
    # particle's is unbounded, however hot.
    h = np.full(5, 0.02)
    x = np.array([[0.0, 0, 0], [0.035, 0, 0], [1.0, 0, 0], [1.042, 0, 0], [3.0, 0, 0]])
    v = np.zeros((5, 3))
    v[2, 0], v[3, 0] = 0.05, -0.05
    pi, pj, r0 = (np.array([0, 2], np.int32), np.array([1, 3], np.int32), np.zeros(2))
    n = 5
    a = np.full(n, 1e-4)
    force, diss, heat, closing, damping, touching = (np.zeros((n, 3)),
                                                     *(np.zeros(n) for _ in range(5)))
    kernels.pair_forces(pi, pj, r0, x, v, np.full(n, RHO0), h, np.ones(n), BETA, a, a,
                        np.full(n, 1e-3), np.full(n, 2.0), np.ones(n), np.full(n, 0.009),
                        0.5, 1.0, 0.1, np.full(n, 0.05), force, diss, heat, closing, damping,
                        np.zeros(2), touching)
    np.testing.assert_array_equal(touching, [1, 1, 0, 0, 0])
    assert closing[2] == closing[3] == pytest.approx(0.1)
    assert np.all(force[2:] == 0.0)
    wave, rate = np.empty(n), np.empty(n)
    rho = np.full(n, RHO0)
    kernels.particle_step_bounds(h, rho, rho, np.full(n, 2.0), closing, damping, touching,
                                 wave, rate)
    np.testing.assert_allclose(wave[:2], h[:2] / 2.0)  # touching, at rest: l / c
    np.testing.assert_allclose(wave[2:4], h[2:4] / (kernels.CLOSING_WEIGHT * 0.1))
    assert wave[4] == np.inf


def test_pair_forces_conserve_momentum_and_dissipate():
    # Given random compressed particles with random velocities and viscosity on,
    # Then forces sum to zero (round-off) and every pair's dissipation is >= 0.
    b, x, v, rng = jittered_block(3, seed=0)
    n = len(x)
    rho, (pi, pj, r0) = density(b, x)
    a = rng.uniform(0.0, 1e-4, n)
    mass = np.full(n, 1e-3)
    force, diss, heat, closing, damping = np.zeros((n, 3)), *(np.zeros(n) for _ in range(4))
    coef = np.zeros(len(pi))
    kernels.pair_forces(pi, pj, r0, x, v, b["rho0"], b["h"], b["nhat"], BETA, a, a, mass,
                        np.full(n, 0.5), rng.uniform(0.3, 1.0, n), np.full(n, 0.009),
                        0.5, 1.0, 0.1, np.ones(n), force, diss, heat, closing, damping, coef,
                        np.zeros(n))
    scale = np.abs(force).sum()
    assert scale > 0
    np.testing.assert_allclose(force.sum(axis=0), 0.0, atol=1e-14 * scale)
    assert np.all(diss >= 0) and diss.sum() > 0
    assert abs(heat.sum()) < 1e-14 * np.abs(heat).sum()  # conduction moves heat, makes none
    # The viscous work at the forces' own velocities is the dissipation they report.
    power = np.zeros(n)
    kernels.viscous_work(pi, pj, coef, v, v, mass, power)
    np.testing.assert_allclose(power, diss, rtol=1e-12, atol=1e-15 * diss.max())


def test_a_pairs_viscous_heat_warms_both_particles_alike_per_gram():
    # Given two approaching particles, one a body's corner with 1/8 of the other's mass, in
    # a compressed pair (viscosity only, a = 0), When their viscous dissipation is computed,
    # Then each particle takes the pair's heat in proportion to its mass, so both warm by
    # the same heat per gram, and the two shares add up to coef |v_ij|^2; the viscous work
    # at the forces' own velocities shares the same way.
    rest = 0.1
    x = np.array([[0.0, 0.0, 0.0], [0.09, 0.0, 0.0]])
    v = np.array([[0.2, 0.05, 0.0], [-0.1, 0.0, 0.0]])
    mass = np.array([1e-3, 0.125e-3])
    pi, pj, r0 = np.array([0]), np.array([1]), np.array([rest])
    force, diss, heat, closing, damping = np.zeros((2, 3)), *(np.zeros(2) for _ in range(4))
    coef = np.zeros(1)
    kernels.pair_forces(pi, pj, r0, x, v, np.full(2, RHO0), np.full(2, rest / 2), np.full(2, 8.0),
                        BETA, np.zeros(2), np.zeros(2), mass, np.full(2, 0.5), np.ones(2),
                        np.full(2, 0.009), 0.5, 1.0, 0.0, np.full(2, rest), force, diss, heat,
                        closing, damping, coef, np.zeros(2))
    assert coef[0] > 0
    assert diss.sum() == pytest.approx(coef[0] * np.sum((v[0] - v[1]) ** 2), rel=1e-14)
    assert diss[0] / mass[0] == pytest.approx(diss[1] / mass[1], rel=1e-14)
    power = np.zeros(2)
    kernels.viscous_work(pi, pj, coef, v, v, mass, power)
    np.testing.assert_allclose(power, diss, rtol=1e-14)


def test_viscous_work_at_the_kick_midpoint_is_the_kinetic_energy_the_kick_removes():
    # Given approaching particles with viscosity only (no pressure: a = 0), When their
    # momenta are kicked by the viscous forces for dt, Then the kinetic energy lost equals
    # the viscous work at the kick's midpoint velocities times dt, to round-off (the exact
    # heating of the kick-drift-kick scheme), whereas the dissipation at the forces' own
    # velocities differs from it at first order in dt.
    pi, pj, coef, damping, v, mass, force, diss = viscous_block(seed=3)
    dt = 0.3 / damping.max()
    p0 = mass[:, None] * v
    p1 = p0 + dt * force
    lost = 0.5 * (np.sum(p0**2, axis=1) - np.sum(p1**2, axis=1)) / mass
    power = np.zeros(len(mass))
    kernels.viscous_work(pi, pj, coef, v, 0.5 * (p0 + p1) / mass[:, None], mass, power)
    assert power.sum() * dt == pytest.approx(lost.sum(), rel=1e-12)
    assert abs(diss.sum() * dt / lost.sum() - 1.0) > 0.01


def test_threaded_pair_passes_agree_with_one_thread_to_round_off():
    # Given a compressed, jittered block with random velocities, When the pair passes run in
    # three per-thread sums (added afterwards) instead of one, Then density, forces,
    # dissipation, heat, closing speed, damping and viscous work agree to round-off.
    b, x, v, rng = jittered_block(4, seed=5)
    n = len(x)
    _, (pi, pj, r0) = density(b, x)
    args = (pi, pj, r0, x, b["rho0"], b["h"], b["nhat"], BETA, 2.0)  # (a stiffened contact)
    one, three = one_and_three_threads(kernels._density_range, kernels._density_threads,
                                       len(pi), args, lambda: (b["rho0"].copy(), np.zeros(n)))
    for p, q in zip(one, three, strict=True):
        np.testing.assert_allclose(q, p, rtol=1e-13, atol=1e-15)
    a = rng.uniform(0.0, 1e-4, n)
    common = (pi, pj, r0, x, v, b["rho0"], b["h"], b["nhat"], BETA, 2.0, a, a, np.full(n, 1e-3),
              np.full(n, 0.5), rng.uniform(0.3, 1.0, n), np.full(n, 0.009), 0.5, 0.25, 1.0,
              0.1, np.ones(n), 1.0, np.zeros(n, dtype=np.int64), 0)

    one, three = one_and_three_threads(
        kernels._forces_range, kernels._forces_threads, len(pi), common,
        lambda: (np.zeros((n, 3)), *(np.zeros(n) for _ in range(4)), np.zeros(len(pi)),
                 np.zeros(n)))
    assert np.abs(one[0]).sum() > 0 and one[1].sum() > 0
    for p, q in zip(one, three, strict=True):
        np.testing.assert_allclose(q, p, rtol=1e-12, atol=1e-14 * np.abs(p).max())
    vm = v + rng.normal(0, 0.01, v.shape)
    (w1,), (w3,) = one_and_three_threads(kernels._work_range, kernels._work_threads, len(pi),
                                         (pi, pj, one[5], v, vm, np.full(n, 1e-3)),
                                         lambda: (np.zeros(n),))
    np.testing.assert_allclose(w3, w1, rtol=1e-12, atol=1e-14 * np.abs(w1).max())


def test_the_bins_passes_partition_the_pair_terms():
    # Given a compressed, jittered, moving block with pressure, viscosity and conduction, and
    # its particles spread over three step bins, When the pair kernel runs once per bin
    # (each pass taking the terms of its bin only), Then the passes' forces, dissipation,
    # heat and damping add up to the one pass of every term (all in bin 0) to round-off;
    # each pass's forces sum to zero (every term pushes its pair equally and oppositely);
    # each pair's viscous coefficient is written by one pass only, its finer end's.
    b, x, v, rng = jittered_block(4, seed=11)
    n = len(x)
    _, (pi, pj, r0) = density(b, x)
    a = rng.uniform(1e-5, 1e-4, n)
    args = (pi, pj, r0, x, v, b["rho0"], b["h"], b["nhat"], BETA, a, a, np.full(n, 1e-3),
            np.full(n, 0.5), rng.uniform(0.3, 1.0, n), np.full(n, 0.009), 0.5, 1.0, 0.1, np.ones(n))

    def one_pass(level, pass_level, coef):
        out = (np.zeros((n, 3)), *(np.zeros(n) for _ in range(5)))
        force, diss, heat, closing, damping, touching = out
        kernels.pair_forces(*args, force, diss, heat, closing, damping, coef, touching,
                            level=level, pass_level=pass_level)
        return out

    coef_all = np.zeros(len(pi))
    whole = one_pass(None, 0, coef_all)
    level = rng.integers(0, 3, n)
    coef = np.full(len(pi), -1.0)  # (what no pass writes stays -1)
    passes = [one_pass(level, k, coef) for k in range(3)]
    for q in (0, 1, 2, 4):  # force, dissipation, heat, damping: sums over the passes
        total = sum(p[q] for p in passes)
        np.testing.assert_allclose(total, whole[q], rtol=1e-12,
                                   atol=1e-14 * np.abs(whole[q]).max())
    for q in (3, 5):  # closing speed, touching: the largest over the passes
        np.testing.assert_array_equal(np.max([p[q] for p in passes], axis=0), whole[q])
    assert np.abs(whole[0]).max() > 0 and whole[1].sum() > 0 and np.abs(whole[2]).max() > 0
    for p in passes:
        assert np.abs(p[0]).max() > 0
        np.testing.assert_allclose(p[0].sum(axis=0), 0.0, atol=1e-13 * np.abs(p[0]).sum())
    np.testing.assert_array_equal(coef, coef_all)  # every pair written, with the same value
    # The bins the pass skips leave no trace: one particle's bin moved off every pass.
    lone = level.copy()
    lone[0] = 7
    f = sum(one_pass(lone, k, np.zeros(len(pi)))[0] for k in range(3))
    ours = (pi == 0) | (pj == 0)
    assert not np.allclose(f, whole[0]) and np.count_nonzero(ours) > 0
