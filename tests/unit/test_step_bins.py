"""Step bins per particle: assignment, the neighbour limiter, the per-particle bounds."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from hybrid_fx.particles import kernels
from hybrid_fx.step_bins import assign_bins, limit_bins, update_fraction
from hybrid_fx.step_bounds import StepBounds, StepPolicy


def test_bins_are_the_largest_power_of_two_within_the_own_step():
    base = 3e-3
    own = base * np.array([1.0, 1.999, 2.0, 3.9, 4.0, 8.0, 1e9, np.inf])
    assert assign_bins(own, base, max_level=3).tolist() == [0, 0, 1, 1, 2, 3, 3, 3]
    # Exactly at a power of two (any base): that bin, never one above.
    for b in (1e-3, 3e-3, 7.1e-4):
        k = np.arange(6)
        assert assign_bins(b * np.ldexp(1.0, k), b, max_level=10).tolist() == k.tolist()
        below = np.nextafter(b * np.ldexp(1.0, k[1:]), 0)
        assert assign_bins(below, b, max_level=10).tolist() == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("base, level, match", [(0.0, 2, "base_step"), (1e-3, -1, "max_level"),
                                                (2e-3, 2, "exceeds")])
def test_bad_bin_arguments_are_refused(base, level, match):
    with pytest.raises(ValueError, match=match):
        assign_bins(np.array([1.5e-3, 1.0]), base, max_level=level)


def test_a_nan_own_step_is_refused():
    with pytest.raises(ValueError, match="not a number"):
        assign_bins(np.array([1e-3, np.nan]), 1e-3, max_level=2)


def test_limited_bins_are_the_hop_distance_minimum():
    rng = np.random.default_rng(7)
    n = 300
    pi = rng.integers(0, n, 500).astype(np.int32)
    pj = rng.integers(0, n, 500).astype(np.int32)
    bins = rng.integers(0, 7, n)
    bins[rng.integers(0, n, 5)] = 0
    k = limit_bins(pi, pj, bins)
    hops = shortest_path(coo_matrix((np.ones(pi.size), (pi, pj)), shape=(n, n)),
                         unweighted=True, directed=False)
    expected = np.min(bins[None, :] + hops, axis=1)
    assert np.array_equal(k, expected)
    assert np.all(np.abs(k[pi] - k[pj]) <= 1)
    assert np.all(k <= bins)


def test_a_chain_steps_down_towards_its_fine_end():
    pi = np.arange(9, dtype=np.int32)
    k = limit_bins(pi, pi + 1, np.r_[0, np.full(9, 6)])
    assert k.tolist() == [0, 1, 2, 3, 4, 5, 6, 6, 6, 6]


def test_update_fraction_counts_one_update_per_bin_period():
    assert update_fraction(np.array([0, 1, 2, 2])) == pytest.approx(0.5)
    assert update_fraction(np.zeros(4, dtype=np.int64)) == 1.0


def test_particle_bounds_are_the_formulas_and_their_minima_the_global_step():
    rng = np.random.default_rng(3)
    n = 50
    h, rho0 = rng.uniform(0.01, 0.03, n), np.full(n, 2.7)
    rho = rho0 * rng.uniform(0.9, 1.6, n)
    c, closing = rng.uniform(0.3, 0.9, n), rng.uniform(0.0, 0.5, n)
    damping = rng.uniform(0.0, 40.0, n)
    c[0] = closing[0] = 0.0   # nothing moves: unbounded
    damping[:3] = 0.0          # not damped: unbounded
    wave, rate = np.empty(n), np.empty(n)
    kernels.particle_step_bounds(h, rho0, rho, c, closing, damping, np.ones(n), wave, rate)
    ell = h * (rho0 / rho) ** (1 / 3)
    with np.errstate(divide="ignore"):
        np.testing.assert_allclose(
            wave[1:], ell[1:] / (c[1:] + kernels.CLOSING_WEIGHT * closing[1:]), rtol=1e-14)
        assert wave[0] == np.inf and np.all(rate[:3] == np.inf)
        np.testing.assert_allclose(rate[3:], 1 / (2 * damping[3:]), rtol=1e-14)
    policy = StepPolicy(cfl=0.4, rate_interval=1.0, viscous_safety=0.6)
    dt, _ = policy.step(StepBounds(wave=wave.min(), rate=rate.min()))
    assert policy.particle_steps(wave, rate).min() == dt
