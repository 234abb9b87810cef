"""The right-hand side split by step bins: the bins' terms partition the rates (any ranks)."""

import numpy as np
from mpi4py import MPI

from hybrid_fx.binned_rates import BinnedRates
from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import set_up
from tests.conftest import plate_scene, squeezed_state


def colliding_blocks():
    """The conftest blocks squeezed into contact, jittered, with random velocities and
    entropies (every term at work): (sim, state)."""
    sim = set_up(MPI.COMM_WORLD, parse_scene(plate_scene()))
    return sim, squeezed_state(sim, centre=[0, 0, 0.26], scale=[0.97, 0.95, 0.84],
                               jitter=2e-3, seed=7, momentum_spread=0.02)


def bins_by_key(particles, seed, top):
    """Random bins 0..top keyed by particle (the same on any number of ranks)."""
    return (np.random.default_rng(seed).integers(0, top + 1, particles.key.max() + 1)
            [particles.key]).astype(np.int64)


def test_the_bins_terms_add_up_to_the_rates_and_each_bin_conserves_momentum():
    # Given the blocks in contact (pressure, viscosity, conduction, stencil and element
    # terms all at work) and their particles in three random bins, When the rates are
    # computed bin by bin, Then the bins' forces and entropy rates add up to the rates to
    # round-off, and each bin's forces sum to zero over all ranks.
    comm = MPI.COMM_WORLD
    sim, y = colliding_blocks()
    model = sim.model
    whole = model.rates(0.0, y)
    terms = BinnedRates(model)
    terms.level = bins_by_key(model.particles, seed=3, top=2)
    rows = terms.rates_by_level(0.0, y, top=2)
    scale = comm.allreduce(float(np.abs(whole[:, 3:6]).max()), op=MPI.MAX)
    assert scale > 0
    # every kind of term is at work: contact pairs, viscosity, conduction, elements
    assert comm.allreduce(int(np.count_nonzero(model.r0 == 0))) > 0
    assert comm.allreduce(int(np.count_nonzero(model.viscous.coef))) > 0
    assert model.elements is not None and model.density_model.stencil is not None
    np.testing.assert_allclose(rows[:, :, 3:6].sum(axis=0), whole[:, 3:6], rtol=0,
                               atol=1e-12 * scale)
    np.testing.assert_allclose(rows[:, :, 6].sum(axis=0), whole[:, 6], rtol=1e-10,
                               atol=1e-14 * np.abs(whole[:, 6]).max(initial=1.0))
    for k in range(3):
        total = comm.allreduce(rows[k, :, 3:6].sum(axis=0), op=MPI.SUM)
        bin_scale = comm.allreduce(float(np.abs(rows[k, :, 3:6]).sum()), op=MPI.SUM)
        assert bin_scale > 0
        np.testing.assert_allclose(total, 0.0, atol=1e-13 * bin_scale)


def test_one_bin_gives_the_rates_bit_for_bit_and_bins_above_top_are_left_out():
    # Given the blocks in contact with every particle in bin 0, Then bin 0's rates are the
    # rates exactly; with bins 0-1 and top 0, the bin-1 terms are left out: bin 0's rows
    # are the rates less the bin-1 terms (those of the top-1 evaluation's row 1).
    sim, y = colliding_blocks()
    model = sim.model
    whole = model.rates(0.0, y)
    terms = BinnedRates(model)
    rows = terms.rates_by_level(0.0, y, top=0)
    assert rows.shape[0] == 1
    np.testing.assert_array_equal(rows[0, :, 3:], whole[:, 3:])
    terms.level = bins_by_key(model.particles, seed=5, top=1)
    both = terms.rates_by_level(0.0, y, top=1)
    low = terms.rates_by_level(0.0, y, top=0)
    np.testing.assert_array_equal(low[0], both[0])


def test_regrouped_rates_are_the_last_evaluation_in_the_new_bins():
    # Given an evaluation in one set of bins, When the bins change and the terms are
    # regrouped, Then the rows are those of a fresh evaluation in the new bins, exactly.
    sim, y = colliding_blocks()
    model = sim.model
    terms = BinnedRates(model)
    terms.level = bins_by_key(model.particles, seed=1, top=2)
    terms.rates_by_level(0.0, y, top=2)
    terms.level = bins_by_key(model.particles, seed=2, top=2)
    again = terms.regrouped_rates(top=2)
    fresh = terms.rates_by_level(0.0, y, top=2)
    np.testing.assert_array_equal(again[:, :, 3:], fresh[:, :, 3:])
