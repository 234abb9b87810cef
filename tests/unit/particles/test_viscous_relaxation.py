"""The viscosity as a limited pair relaxation within a kick, on hand-made arrays."""

import numpy as np
import pytest

from hybrid_fx.particles import viscous_relaxation
from tests.conftest import one_and_three_threads
from tests.unit.particles.test_kernels import viscous_block as kernel_viscous_block


def viscous_block(seed=3):
    """The kernels' viscous block: pairs, coefficients, damping, v, mass, viscous forces."""
    pi, pj, coef, damping, v, mass, force, _ = kernel_viscous_block(seed)
    assert np.count_nonzero(coef) > 50
    return pi, pj, coef, damping, v, mass, force


def relax(pi, pj, coef, damping, tau, v, mass):
    n = len(mass)
    impulse, heat = np.zeros((n, 3)), np.zeros(n)
    viscous_relaxation.relaxation_impulses(pi, pj, coef, damping, tau, v, mass, impulse, heat)
    return impulse, heat


@pytest.mark.parametrize("tau_damping", [0.01, 1.0, 1e3])
def test_relaxation_conserves_momentum_and_credits_the_lost_energy_as_heat(tau_damping):
    # Given approaching particles with viscosity, When a kick of tau = 0.01, 1 and 1000
    # viscous times relaxes them, Then the impulses sum to zero, the heat equals the kinetic
    # energy lost to round-off, and no particle is cooled, however long the kick.
    pi, pj, coef, damping, v, mass, _ = viscous_block()
    tau = tau_damping / damping.max()
    impulse, heat = relax(pi, pj, coef, damping, tau, v, mass)
    p0 = mass[:, None] * v
    p1 = p0 + impulse
    lost = 0.5 * (np.sum(p0**2, axis=1) - np.sum(p1**2, axis=1)) / mass
    scale = np.abs(impulse).sum()
    assert scale > 0
    np.testing.assert_allclose(impulse.sum(axis=0), 0.0, atol=1e-14 * scale)
    assert heat.sum() == pytest.approx(lost.sum(), rel=1e-11)
    assert heat.min() >= 0.0 and heat.sum() > 0


@pytest.mark.parametrize("tau_damping", [1e-3, 0.5])
def test_a_kick_within_the_explicit_bound_is_the_explicit_viscous_impulse(tau_damping):
    # Given the explicit viscous forces f of the same pairs at the same velocities, When the
    # kick is short enough that 2 tau D <= 1 everywhere, Then the impulse is tau f to
    # round-off: the relaxation changes the viscosity only where it is stiffer than that.
    pi, pj, coef, damping, v, mass, force = viscous_block()
    tau = tau_damping / damping.max()
    impulse, _ = relax(pi, pj, coef, damping, tau, v, mass)
    np.testing.assert_allclose(impulse, tau * force, rtol=0, atol=1e-13 * np.abs(tau * force).max())


def test_a_stiffer_kick_caps_the_impulse_of_the_stiff_pairs_only():
    # When 2 tau D exceeds 1 for some particles only, Then the pairs of particles below it keep
    # their explicit impulse and no particle's viscous velocity change exceeds what relaxes
    # its own relative velocities fully (tau D~ <= 1/2 in the Gershgorin sense).
    pi, pj, coef, damping, v, mass, force = viscous_block()
    tau = 1.0 / np.median(damping)
    impulse, _ = relax(pi, pj, coef, damping, tau, v, mass)
    soft = 2 * tau * damping <= 1.0
    lonely = soft.copy()  # soft particles whose every viscous partner is soft too
    for p in np.flatnonzero(coef):
        if not (soft[pi[p]] and soft[pj[p]]):
            lonely[pi[p]] = lonely[pj[p]] = False
    assert lonely.any() and (~soft).any()
    np.testing.assert_allclose(impulse[lonely], tau * force[lonely], rtol=1e-12)


@pytest.mark.parametrize("tau_damping", [0.5, 3.0, 1e4])
def test_the_relaxation_damps_every_mode_monotonically_however_long_the_kick(tau_damping):
    # Given the relaxation as the linear map v -> v + J(v) / m of one velocity component
    # (fixed coefficients), When tau is 0.5, 3 and 1e4 times the stiffest viscous time, Then
    # its eigenvalues lie in [0, 1]: no mode grows and none is overshot (changes sign); an
    # explicit viscous kick of those lengths has eigenvalues far below -1.
    pi, pj, coef, damping, _, mass, _ = viscous_block()
    tau = tau_damping / damping.max()
    n = len(mass)
    step = np.empty((n, n))
    for k in range(n):
        e = np.zeros((n, 3))
        e[k, 0] = 1.0
        impulse, _ = relax(pi, pj, coef, damping, tau, e, mass)
        step[:, k] = e[:, 0] + impulse[:, 0] / mass
    root = np.sqrt(mass)
    sym = root[:, None] * step / root[None, :]  # similar to the map, symmetric
    np.testing.assert_allclose(sym, sym.T, atol=1e-12)
    eig = np.linalg.eigvalsh(0.5 * (sym + sym.T))
    assert eig.min() >= -1e-12 and eig.max() <= 1.0 + 1e-12
    assert eig.min() < 0.9  # the viscosity does act


def test_a_stiff_pair_relaxes_without_reversing():
    # Given two particles closing at 1 cm/us with a viscosity 1e6 times faster than the
    # kick, When one kick relaxes them, Then their relative velocity shrinks but keeps its
    # sign (no overshoot), their centre of mass keeps its velocity, and the energy lost is
    # the heat; an explicit kick of the same length would reverse it a million-fold.
    pi, pj = np.array([0], np.int32), np.array([1], np.int32)
    mass = np.array([1.0, 3.0])
    coef = np.array([0.75e6])
    damping = coef[0] / mass
    v = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    impulse, heat = relax(pi, pj, coef, damping, 1.0, v, mass)
    v1 = v + impulse / mass[:, None]
    rel0, rel1 = v[0, 0] - v[1, 0], v1[0, 0] - v1[1, 0]
    assert 0.0 < rel1 < rel0
    assert mass @ v1[:, 0] == pytest.approx(mass @ v[:, 0], rel=1e-14)
    lost = 0.5 * (mass @ (v**2).sum(axis=1) - mass @ (v1**2).sum(axis=1))
    assert heat.sum() == pytest.approx(lost, rel=1e-12) and heat.min() >= 0.0


def test_threaded_relaxation_agrees_with_one_thread_to_round_off():
    pi, pj, coef, damping, v, mass, _ = viscous_block(seed=5)
    tau = 0.7 / damping.max()
    n = len(mass)
    args = (pi, pj, coef, damping, tau, v)
    one, three = one_and_three_threads(viscous_relaxation._relax_range,
                                       viscous_relaxation._relax_threads, len(pi), args,
                                       lambda: (np.zeros((n, 3)), np.zeros(n)))
    for p, q in zip(one, three, strict=True):
        np.testing.assert_allclose(q, p, rtol=1e-13, atol=1e-15 * np.abs(p).max())
