"""The particles' EOS by material and the entropy variable X (no mesh, no communicator)."""

import numpy as np
import pytest

from hybrid_fx.eos import EquationOfState
from hybrid_fx.materials import ALUMINIUM, KEVLAR, TUNGSTEN
from hybrid_fx.model import X_MIN, MaterialState

MATERIALS = [ALUMINIUM, TUNGSTEN, KEVLAR]


def mixed_particles(n=30, seed=3):
    rng = np.random.default_rng(seed)
    material = rng.integers(0, len(MATERIALS), n).astype(np.int32)
    mass = rng.uniform(1e-4, 1e-3, n)
    return material, mass, rng


def test_each_particle_gets_its_own_materials_eos():
    # Given particles of three materials interleaved at random compressions and entropies,
    # When the stacked EOS pass evaluates them, Then each particle's u, P, theta and c are
    # its own material's EOS evaluated alone, to round-off.
    material, mass, rng = mixed_particles()
    states = MaterialState(MATERIALS, material, mass)
    rho0 = np.array([m.density for m in MATERIALS])[material]
    rho = rho0 * rng.uniform(1.0, 1.6, material.size)
    x = np.exp(rng.uniform(0.0, 3.0, material.size))
    got = states.evaluate(rho, x)
    for k, mat in enumerate(MATERIALS):
        mine = material == k
        assert mine.any()
        alone = EquationOfState(mat.reference_table()).evaluate(
            rho[mine], mat.specific_heat * np.log(x[mine]))
        for g, a in zip(got, alone, strict=True):
            np.testing.assert_allclose(g[mine], a, rtol=1e-13, atol=1e-300)
    assert np.all(got[1] > 0.0)  # compressed, hot: positive pressure


def test_entropy_and_entropy_variable_are_inverse():
    # Given total entropies S [Mbar cm3/kK] of mixed particles, When turned into X and back,
    # Then S is recovered to round-off, and S = m c_v ln X.
    material, mass, rng = mixed_particles()
    states = MaterialState(MATERIALS, material, mass)
    cv = np.array([m.specific_heat for m in MATERIALS])[material]
    entropy = mass * cv * rng.uniform(0.0, 5.0, material.size)
    x = states.entropy_variable(entropy)
    np.testing.assert_allclose(x, np.exp(entropy / (mass * cv)), rtol=1e-15)
    np.testing.assert_allclose(states.entropy(x), entropy, rtol=1e-12, atol=1e-30)


def test_a_vanishing_entropy_variable_reads_the_floor_not_minus_infinity():
    # Given X = 0 (conduction cooled a particle to the floor), Then its entropy is that of
    # X_MIN: finite, so the EOS gives a finite, cold state rather than NaN.
    material, mass, _ = mixed_particles(n=3)
    states = MaterialState(MATERIALS, material, mass)
    x = np.zeros(3)
    assert np.all(np.isfinite(states.entropy(x)))
    np.testing.assert_array_equal(states.specific_entropy(x),
                                  states.cv * np.log(X_MIN))


def test_one_material_index_per_mass_is_required():
    with pytest.raises(ValueError, match="one entry per particle"):
        MaterialState(MATERIALS, np.zeros(3, dtype=np.int32), np.ones(4))
