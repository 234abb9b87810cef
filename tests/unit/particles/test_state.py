"""The compiled per-particle passes of hybrid_fx.particles.state."""

import numpy as np

from hybrid_fx.particles import state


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


def test_same_values_is_array_equal():
    rng = np.random.default_rng(8)
    a = rng.normal(size=(50, 3))
    assert state.same_values(a, a.copy())
    for i, c in ((0, 0), (49, 2), (17, 1)):
        b = a.copy()
        b[i, c] = np.nextafter(b[i, c], np.inf)
        assert not state.same_values(a, b)
    nan = a.copy()
    nan[3, 1] = np.nan
    assert not state.same_values(nan, nan.copy())  # as np.array_equal
    assert not state.same_values(a, a[:49])
    assert state.same_values(a[:0], a[:0])
