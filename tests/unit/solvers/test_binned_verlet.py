"""Kick-drift-kick with step bins: the schedule, momentum, the global scheme as one bin."""

import numba
import numpy as np
import pytest
from mpi4py import MPI

import hybrid_fx  # noqa: F401  (sets up the DOLFINx wheel before petsc4py)
from hybrid_fx.scene import SceneError, parse_scene
from hybrid_fx.solvers import binned_verlet
from hybrid_fx.solvers.binned_verlet import boundary_top, weighted_sum
from hybrid_fx.solvers.run import set_up
from tests.conftest import plate_scene


def test_a_boundary_closes_the_bins_whose_periods_end_there():
    # bin k's periods end at multiples of 2^k; 0 and the cycle's end close every bin
    assert [boundary_top(p, 3) for p in range(9)] == [3, 0, 1, 0, 2, 0, 1, 0, 3]
    assert boundary_top(0, 0) == 0 and boundary_top(1, 0) == 0
    assert [boundary_top(p, 2) for p in (2, 4, 6, 8)] == [1, 2, 1, 2]


def test_a_kick_weights_bin_k_by_two_to_the_k_and_skips_empty_bins():
    rng = np.random.default_rng(0)
    rows = rng.normal(size=(4, 5, 7))
    occupied = np.array([False, True, True, True])
    got = weighted_sum(rows, 2, occupied)
    np.testing.assert_allclose(got, 2 * rows[1] + 4 * rows[2], rtol=1e-15)
    # one bin in use: that bin's rows times a power of two, exactly
    np.testing.assert_array_equal(weighted_sum(rows, 3, np.array([0, 0, 1, 0], bool)),
                                  4 * rows[2])
    assert not weighted_sum(rows, 0, occupied).any()


def blocks(**numerics):
    """The conftest blocks, the flyer starting just outside contact, to 0.4 us.

    The faces 0.0134 cm apart: as far from meeting (the cells' faces) as 0.10 cm was when
    eq 5 acted between every pair (2 h = 0.0866 cm).
    """
    scene = plate_scene(**numerics)
    scene["bodies"][1]["center"] = [0, 0, 0.4134]
    return set_up(MPI.COMM_WORLD, parse_scene(scene))


def run_blocks(sim, t_end=0.4):
    integ, model = sim.integrator, sim.model
    integ.evaluate()
    y = integ.state()
    e0, p0 = sum(model.energies(y)), model.momentum(y)
    while integ.time < t_end * (1 - 1e-12):
        integ.step(max_dt=t_end - integ.time)
    integ.evaluate()
    y = integ.state()
    return (abs(sum(model.energies(y)) - e0) / e0, model.momentum(y) - p0,
            float(np.abs(p0).max()), y)


def test_bins_keep_momentum_to_round_off_and_the_energy_bounded(monkeypatch):
    # Given the blocks colliding (pressure, stencil, viscosity, conduction and elements),
    # When they step with bins up to 2 (the particles far from the contact coarser; the
    # limiter at one bin per hop and refinement whenever a bound asks, so that these small
    # blocks have coarse particles at all), Then momentum is conserved to round-off (every
    # term's impulses sum to zero), the bins did fewer particle updates than a global
    # step, the particles the contact reached within a cycle went to finer bins there, and
    # the energy error stays within 5e-3 (measured 2026-12-20: 7.1e-4 in 30 steps).
    monkeypatch.setattr(binned_verlet, "LIMITER_HOPS", 1)
    monkeypatch.setattr(binned_verlet, "REFINE_BELOW", 1.0)
    sim = blocks(step_bins=2)
    err, dp, p_scale, _ = run_blocks(sim)
    bins = sim.integrator.bins
    updates = MPI.COMM_WORLD.allreduce(bins.updates)
    particles = MPI.COMM_WORLD.allreduce(sim.model.size_local)
    assert np.abs(dp).max() < 1e-13 * p_scale
    assert updates < 0.9 * sim.integrator.steps * particles
    assert bins.largest_used >= 1
    assert MPI.COMM_WORLD.allreduce(bins.refined) > 0 and bins.regroups > 0
    assert err < 5e-3


def test_one_bin_for_every_particle_is_the_global_step_bit_for_bit(monkeypatch):
    # Given every particle held in the plan's bin (no coarser bin, no refinement), Then
    # the binned cycles take the global kick-drift-kick's steps and give its state exactly
    # (one thread: the threaded sums are the same in both, but not across thread counts).
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        glob = run_blocks(blocks())
        monkeypatch.setattr(binned_verlet, "assign_bins",
                            lambda own, base, max_level: np.zeros(own.shape, dtype=np.int64))
        monkeypatch.setattr(binned_verlet, "REFINE_BELOW", 0.0)
        sim = blocks(step_bins=3)
        binned = run_blocks(sim)
    finally:
        numba.set_num_threads(threads)
    assert sim.integrator.bins.largest_used == 0
    np.testing.assert_array_equal(binned[3], glob[3])


@pytest.mark.parametrize("numerics, match", [
    ({"step_bins": 2, "scheme": "2a"}, "numerics.step_bins"),
    ({"step_bins": 2, "viscosity_update": "kick"}, "numerics.step_bins"),
    ({"step_bins": 11}, "numerics.step_bins"),
    ({"step_bins": 1.5}, "numerics.step_bins")])
def test_bins_need_kick_drift_kick_with_the_viscosity_in_the_rates(numerics, match):
    with pytest.raises(SceneError, match=match):
        parse_scene(plate_scene(**numerics))


@pytest.mark.parametrize("hops", [1, 4])
def test_the_limiter_reaches_its_fixed_point_on_any_number_of_ranks(monkeypatch, hops):
    # Given random bins on the blocks and half the particles free to move (those at a
    # boundary), When the limiter runs, Then fixed particles keep their bins and each free
    # particle's bin (on the scale of 1/hops bin) is the least of its own and its neighbours'
    # within the kernel reach plus one: the fixed point, the same on any partition. (A
    # sweep that passed on bins lowered within it once made 1 and 2 ranks differ.)
    monkeypatch.setattr(binned_verlet, "LIMITER_HOPS", hops)
    sim = blocks(step_bins=3)
    model, bins = sim.model, sim.integrator.bins
    bins.start(0.0, sim.integrator.state())
    key = model.particles.key
    k0 = np.random.default_rng(2).integers(0, 8, key.max() + 1)[key].astype(np.int64)
    free = np.random.default_rng(5).random(key.max() + 1)[key] < 0.5
    k = bins._limited(k0.copy(), free)
    np.testing.assert_array_equal(k[~free], k0[~free])
    assert MPI.COMM_WORLD.allreduce(int(np.count_nonzero(k != k0))) > 0
    # the fixed point, scaled: s_i = min(hops k0_i, min_j s_j + 1) for free i
    nb = model.nbr
    xl = bins.terms.last_positions_local
    d = xl[nb.pi] - xl[nb.pj]
    near = np.einsum("ij,ij->i", d, d) < nb.kernel_reach**2
    pi, pj = nb.pi[near], nb.pj[near]
    s = hops * k0  # the free ones' fixed point, found anew by many Jacobi sweeps here
    for _ in range(8 * hops + 2):
        (sl,) = nb.local_columns((s.astype(np.float64),))
        sl = sl.astype(np.int64)
        cand = sl.copy()
        np.minimum.at(cand, pi, sl[pj] + 1)
        np.minimum.at(cand, pj, sl[pi] + 1)
        s = np.where(free, cand[: k.size], hops * k0)
    np.testing.assert_array_equal(k, s // hops)
