"""The evaluations' step bounds per particle and global (no mesh; serial and mpirun)."""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.model import BoundInputs, ParticleStepBounds
from hybrid_fx.particles.kernels import CLOSING_WEIGHT
from hybrid_fx.step_bounds import StepPolicy

SKIN = 0.01  # [cm]


def inputs(n, rng, *, free=0):
    """Bound inputs of n particles, the first ``free`` touching nothing and at rest."""
    closing = rng.uniform(0.0, 0.3, n)
    damping = rng.uniform(0.0, 50.0, n)
    touching = np.ones(n)
    velocity = rng.normal(0.0, 0.5, (n, 3))
    closing[:free] = damping[:free] = touching[:free] = 0.0
    velocity[:free] = 0.0
    return BoundInputs(closing, damping, touching, np.full(n, 3.0), np.full(n, 0.55),
                       velocity)


def test_the_global_bounds_are_the_minima_over_particles_and_ranks():
    # Given different particles on each rank, When one evaluation is recorded and the
    # bounds taken, Then wave and rate are the minima of the per-particle bounds
    # (l / (c + 2 w) and 1 / (2 damping), l = h (rho0 / rho)^(1/3)) over all ranks, travel is
    # the smallest given (the neighbourhood's), and the next take starts afresh.
    comm = MPI.COMM_WORLD
    rng = np.random.default_rng(11 + comm.rank)
    n = 40 + 7 * comm.rank
    h, rho0 = rng.uniform(0.02, 0.04, n), np.full(n, 2.7)
    part = ParticleStepBounds(h, rho0, skin=SKIN)
    given = inputs(n, rng)
    part.record(given, travel=0.3 + 0.1 * comm.rank)
    ell = h * (rho0 / given.rho) ** (1 / 3)
    wave = ell / (given.c + CLOSING_WEIGHT * given.closing)
    np.testing.assert_allclose(part.wave, wave, rtol=1e-15)
    np.testing.assert_allclose(part.rate, 1.0 / (2.0 * given.damping), rtol=1e-15)
    b = part.take(comm)
    assert b.wave == pytest.approx(comm.allreduce(float(wave.min()), op=MPI.MIN), rel=1e-15)
    assert b.rate == pytest.approx(comm.allreduce(float(part.rate.min()), op=MPI.MIN),
                                   rel=1e-15)
    assert b.travel == 0.3
    assert not part.take(comm).finite


def test_a_free_particle_at_rest_bounds_nothing_and_each_step_is_its_own():
    # Given particles of which some touch nothing, approach nothing and are at rest, When
    # each particle's own step is asked for, Then it is the policy's step of its own wave and
    # rate bounds within its own skin travel, and inf for the free ones.
    rng = np.random.default_rng(5)
    n = 30
    part = ParticleStepBounds(np.full(n, 0.03), np.full(n, 2.7), skin=SKIN)
    given = inputs(n, rng, free=4)
    part.record(given, travel=1.0)
    policy = StepPolicy(cfl=0.4, rate_interval=1.0, viscous_safety=0.6)
    own = part.own_steps(policy, given)
    assert np.all(np.isinf(own[:4]))
    speed = np.sqrt(np.sum(given.velocity[4:] ** 2, axis=1))
    expect = np.minimum(np.minimum(0.4 * part.wave[4:], 0.6 * part.rate[4:]),
                        0.5 * SKIN / speed)
    np.testing.assert_allclose(own[4:], expect, rtol=1e-15)
    assert np.any(own[4:] == 0.5 * SKIN / speed)  # the travel bound binds somewhere


def test_the_inputs_are_there_only_after_an_evaluation():
    part = ParticleStepBounds(np.full(3, 0.03), np.full(3, 2.7), skin=SKIN)
    with pytest.raises(AssertionError, match="no evaluation yet"):
        _ = part.inputs


def test_bounds_found_inside_set_aside_are_discarded_and_the_pending_ones_kept():
    # Given one evaluation's bounds pending, When another (with a shorter wave bound) is
    # recorded inside set_aside, Then the pending bounds are exactly the first evaluation's
    # (the second tightened neither them nor a copy of them), and one after it counts.
    rng = np.random.default_rng(9)
    n = 20
    part = ParticleStepBounds(np.full(n, 0.03), np.full(n, 2.7), skin=SKIN)
    first = inputs(n, rng)
    part.record(first, travel=1.0)
    before = part.pending.as_array().copy()
    faster = first._replace(closing=first.closing + 5.0)  # a much shorter wave bound
    with part.set_aside():
        part.record(faster, travel=0.5)
        assert part.pending.wave < before[0]
    np.testing.assert_array_equal(part.pending.as_array(), before)
    part.record(faster, travel=0.5)
    assert part.pending.wave < before[0]
