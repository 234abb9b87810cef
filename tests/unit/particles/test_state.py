"""The compiled per-particle passes of hybrid_fx.particles.state."""

import numpy as np

from hybrid_fx.particles import state


def pairwise_max(d):
    return float(np.max(np.linalg.norm(d[:, None, :] - d[None, :, :], axis=2)))


def extent_of(d):
    out = np.empty(7)
    state.displacement_extent(d, np.zeros_like(d), out)
    return out


def test_displacement_extent_is_the_largest_displacement_and_the_componentwise_range():
    rng = np.random.default_rng(3)
    x_ref = rng.normal(size=(50, 3))
    d = rng.normal(size=(50, 3))
    out = np.empty(7)
    state.displacement_extent(x_ref + d, x_ref, out)
    assert np.isclose(out[0], np.max(np.sum(d * d, axis=1)))
    assert np.allclose(out[1:4], -d.min(axis=0)) and np.allclose(out[4:7], d.max(axis=0))


def test_relative_displacement_bound_holds_and_is_tight_for_two_bodies():
    # Random displacements: the bound is never below the true largest relative one.
    rng = np.random.default_rng(4)
    for _ in range(20):
        d = rng.normal(size=(40, 3)) * rng.uniform(0.1, 2.0, size=3)
        assert state.relative_displacement_bound(extent_of(d)) >= pairwise_max(d) * (1 - 1e-12)
    # A body moving as a whole onto one at rest: the span, half of twice the largest.
    d = np.zeros((10, 3))
    d[5:, 2] = -0.3
    assert np.isclose(state.relative_displacement_bound(extent_of(d)), 0.3)
    # Everything moving together: nothing moved apart.
    assert state.relative_displacement_bound(extent_of(np.full((10, 3), 0.7))) < 1e-12
    # Nothing to move.
    assert state.relative_displacement_bound(extent_of(np.zeros((0, 3)))) == 0.0


def blocked_state(n, rng):
    y = rng.normal(size=(n, 7))
    return y, rng.normal(size=(n, 7)), rng.uniform(0.5, 2.0, size=n)


def test_kick_adds_the_rates_to_momenta_and_entropy_and_gives_midpoint_velocities():
    rng = np.random.default_rng(5)
    y, r, m = blocked_state(30, rng)
    before = y.copy()
    v_mid = np.empty((30, 3))
    state.kick(y, r, 0.3, m, v_mid)
    assert np.array_equal(y[:, :3], before[:, :3])  # positions stay
    assert np.allclose(y[:, 3:], before[:, 3:] + 0.3 * r[:, 3:], rtol=1e-15, atol=1e-15)
    assert np.allclose(v_mid, 0.5 * (before[:, 3:6] + y[:, 3:6]) / m[:, None], rtol=1e-15)


def test_drift_moves_positions_and_the_prediction_half_kicks_momenta_and_entropy():
    rng = np.random.default_rng(6)
    y, r, m = blocked_state(30, rng)
    before = y.copy()
    predicted = np.empty_like(y)
    state.drift_and_predict(y, r, 0.4, 0.2, m, predicted)
    assert np.allclose(y[:, :3], before[:, :3] + 0.4 * before[:, 3:6] / m[:, None], rtol=1e-15)
    assert np.array_equal(y[:, 3:], before[:, 3:])
    assert np.array_equal(predicted[:, :3], y[:, :3])
    assert np.allclose(predicted[:, 3:], y[:, 3:] + 0.2 * r[:, 3:], rtol=1e-15, atol=1e-15)


def test_force_change_updates_only_the_momentum_rates():
    rng = np.random.default_rng(8)
    _, r, _ = blocked_state(30, rng)
    new, old = rng.standard_normal((30, 3)), rng.standard_normal((30, 3))
    expected = r.copy()
    expected[:, 3:6] += new - old
    state.add_force_change(r, new, old)
    assert np.array_equal(r, expected)


def test_packed_rates_are_the_formulas_to_the_bit():
    rng = np.random.default_rng(9)
    n, halo = 30, 4
    y, _, m = blocked_state(n, rng)
    y[0, 6] = 0.0  # below the floor: theta_s from the floor
    v, force = rng.standard_normal((n, 3)), rng.standard_normal((n + halo, 3))
    diss, heat = rng.random(n + halo), rng.random(n + halo)
    cv, theta = rng.uniform(0.5, 1.0, n), rng.uniform(0.3, 3.0, n)
    out, theta_s = np.empty((n, 7)), np.empty(n)
    state.pack_rates(v, force, diss, heat, m, cv, theta, y, 1e-300, out, theta_s)
    expected_s = theta / np.maximum(y[:, 6], 1e-300)
    assert np.array_equal(theta_s, expected_s)
    assert np.array_equal(out[:, :3], v) and np.array_equal(out[:, 3:6], force[:n])
    assert np.array_equal(out[:, 6], (diss[:n] - heat[:n]) / (m * cv * expected_s))
