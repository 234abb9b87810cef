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
    """The conftest blocks, the flyer starting just outside contact, to 0.4 us."""
    scene = plate_scene(**numerics)
    scene["bodies"][1]["center"] = [0, 0, 0.50]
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


def test_bins_keep_momentum_to_round_off_and_the_energy_bounded():
    # Given the blocks colliding (pressure, stencil, viscosity, conduction and elements),
    # When they step with bins up to 2 (the particles far from the contact coarser), Then
    # momentum is conserved to round-off (every term's impulses sum to zero), the bins
    # did fewer particle updates than a global step, the particles the contact reached
    # within a cycle went to finer bins there, and the energy error stays within 5e-3
    # (measured 2026-12-20: 7.1e-4 in 30 steps, 236 particles refined within cycles).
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
