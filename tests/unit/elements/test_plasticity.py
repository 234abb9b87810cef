"""Eq 21 yield stress and the eqs 16-22 one-step plastic increment: pure arrays."""

import numpy as np
import pytest

from hybrid_fx.elements import plasticity as pl

# Aluminium, Appendix B: Y0, Ymax [Mbar], beta0, n, beta2; mu [Mbar].
AL = dict(Y0=0.0029, Ymax=0.0058, beta0=125.0, n=0.1, beta1=0.0, beta2=0.5)
MU = 0.271


def deviatoric(rng, n):
    a = rng.standard_normal((n, 3, 3))
    a = a + a.transpose(0, 2, 1)
    return a - np.trace(a, axis1=1, axis2=2)[:, None, None] / 3 * np.eye(3)


def scaled_to(S, tau):
    return S * (tau / pl.effective_stress(S))[:, None, None]


def test_hardening_curve_follows_eq_21_and_saturates_at_ymax():
    # Given the aluminium hardening law, cold and undamaged, Then Y = Y0 (1 + 125 eps)^0.1
    # below saturation (1 + 125 eps = 2^10, eps = 8.184) and Ymax beyond it (round-off).
    eps = np.array([0.0, 0.01, 0.1, 1.0, 2.0, 8.0, 8.5, 20.0])
    Y = pl.yield_stress(eps_p=eps, strain_rate=0.0, theta_h=0.0, d=0.0, **AL)
    raw = 0.0029 * (1 + 125 * eps) ** 0.1
    np.testing.assert_allclose(Y, np.minimum(raw, 0.0058), rtol=1e-14)
    assert Y[0] == 0.0029 and np.all(Y[-2:] == 0.0058) and Y[5] < 0.0058
    np.testing.assert_allclose(Y[3], 0.0029 * 126**0.1, rtol=1e-14)  # 4.55 kbar at eps = 1
    assert np.all(np.diff(Y) >= 0)


def test_rate_hardening_adds_linearly_below_the_cap():
    Y = pl.yield_stress(eps_p=0.0, strain_rate=np.array([0.0, 1.0, 2.0]), theta_h=0.0, d=0.0,
                        **{**AL, "beta1": 1e-4})
    np.testing.assert_allclose(np.diff(Y), 1e-4, rtol=1e-10)


def test_thermal_softening_is_linear_in_homologous_temperature_and_clipped():
    # Given theta_h from 0 to 1 (and beyond, clipped), Then Y = Y_cold (1 - 0.5 theta_h),
    # also at saturation (the cap applies before softening), and damage scales Y by (1 - d).
    th = np.array([0.0, 0.25, 0.5, 1.0, 1.5, -0.2])
    for eps in (0.5, 50.0):
        cold = pl.yield_stress(eps_p=eps, strain_rate=0.0, theta_h=0.0, d=0.0, **AL)
        Y = pl.yield_stress(eps_p=eps, strain_rate=0.0, theta_h=th, d=0.0, **AL)
        np.testing.assert_allclose(Y, cold * (1 - 0.5 * np.clip(th, 0, 1)), rtol=1e-14)
    Yd = pl.yield_stress(eps_p=0.5, strain_rate=0.0, theta_h=0.5, d=0.4, **AL)
    np.testing.assert_allclose(Yd, 0.6 * pl.yield_stress(eps_p=0.5, strain_rate=0.0,
                               theta_h=0.5, d=0.0, **AL), rtol=1e-14)
    # beta2 = 1 (Nextel, Kevlar) takes Y to zero at melt, never below.
    assert pl.yield_stress(eps_p=0, strain_rate=0, theta_h=1.2, d=0, **{**AL, "beta2": 1.5}) == 0


def test_one_step_returns_the_stress_to_the_yield_surface():
    # Given deviatoric S 1% above yield, Ep = 0, some damage, When one increment is applied,
    # Then tau(S - (1 - d) 2 mu dEp) = Y: with Cp = I the step is an exact radial return
    # (tolerance 1e-12: round-off only; the brief's 1e-6 is met with room).
    rng = np.random.default_rng(0)
    n = 20
    d = rng.uniform(0.0, 0.5, n)
    Y = np.full(n, 0.0029) * (1 - d)
    S = scaled_to(deviatoric(rng, n), 1.01 * Y)
    dEp, dlam = pl.plastic_increment(S=S, Ep=np.zeros((n, 3, 3)), Y=Y, mu=np.full(n, MU), d=d)
    after = S - ((1 - d) * 2 * MU)[:, None, None] * dEp
    np.testing.assert_allclose(pl.effective_stress(after), Y, rtol=1e-12)
    np.testing.assert_allclose(dlam, 0.01 * Y / ((1 - d) * 2 * MU), rtol=1e-12)
    # The flow is isochoric (trace-free) and normalised: sqrt(dEp:dEp/2) = dlambda.
    np.testing.assert_allclose(np.trace(dEp, axis1=1, axis2=2), 0.0, atol=1e-20)
    np.testing.assert_allclose(pl.effective_plastic_strain_increment(dEp), dlam, rtol=1e-12)


def test_one_step_with_prior_plastic_strain_is_accurate_to_small_strain():
    # Given Ep of size 1e-3 (Cp = I + 2 Ep no longer I), S 1% above yield, Then the return
    # misses the surface by O(|Ep|) of the overshoot: tau after within 1e-5 relative of Y
    # (overshoot 1e-2 times |Ep| ~ 1e-3).
    rng = np.random.default_rng(1)
    n = 20
    Ep = 1e-3 * deviatoric(rng, n)
    Y = np.full(n, 0.0029)
    S = scaled_to(deviatoric(rng, n), 1.01 * Y)
    dEp, dlam = pl.plastic_increment(S=S, Ep=Ep, Y=Y, mu=np.full(n, MU), d=np.zeros(n))
    after = S - 2 * MU * dEp
    np.testing.assert_allclose(pl.effective_stress(after), Y, rtol=1e-5)
    np.testing.assert_allclose(dEp, dEp.transpose(0, 2, 1), atol=1e-18)  # symmetric


def test_no_increment_at_or_below_yield_or_when_fully_damaged():
    rng = np.random.default_rng(2)
    n = 6
    Y = np.full(n, 0.0029)
    S = scaled_to(deviatoric(rng, n), Y * np.array([0.0 + 1e-9, 0.5, 0.99, 1.0, 0.999999, 0.1]))
    dEp, dlam = pl.plastic_increment(S=S, Ep=np.zeros((n, 3, 3)), Y=Y, mu=np.full(n, MU),
                                     d=np.zeros(n))
    assert not dEp.any() and not dlam.any()
    # d = 1: no stiffness left, no flow (and no 0/0).
    dEp, dlam = pl.plastic_increment(S=np.zeros((1, 3, 3)), Ep=np.zeros((1, 3, 3)),
                                     Y=np.zeros(1), mu=np.full(1, MU), d=np.ones(1))
    assert np.isfinite(dEp).all() and not dEp.any() and not dlam.any()


def test_an_isotropic_stress_does_not_flow():
    # A = 0 (Cp S + S Cp isotropic) has no flow direction: zero increment even above yield.
    S = np.eye(3)[None] * 0.01
    dEp, dlam = pl.plastic_increment(S=S, Ep=np.zeros((1, 3, 3)), Y=np.full(1, 0.0029),
                                     mu=np.full(1, MU), d=np.zeros(1))
    assert not dEp.any() and not dlam.any()


@pytest.mark.parametrize("measure,factor", [(pl.EffectiveStrain.MULTIPLIER, 0.5),
                                            (pl.EffectiveStrain.VON_MISES, 1 / np.sqrt(3)),
                                            (pl.EffectiveStrain.WORK_CONJUGATE, 1.0)])
def test_effective_plastic_strain_of_simple_shear(measure, factor):
    # Given a plastic simple shear gamma (dEp_xy = dEp_yx = gamma/2), Then the measures are
    # gamma/2 (default, eq 16's multiplier), gamma/sqrt(3) (von Mises) and gamma (conjugate).
    gamma = 0.02
    dEp = np.zeros((1, 3, 3))
    dEp[0, 0, 1] = dEp[0, 1, 0] = gamma / 2
    np.testing.assert_allclose(pl.effective_plastic_strain_increment(dEp, measure),
                               factor * gamma, rtol=1e-14)


def test_work_conjugate_measure_gives_the_plastic_work():
    # Given a radial return from Ep = 0, Then S:dEp = tau * (work-conjugate increment).
    rng = np.random.default_rng(3)
    S = scaled_to(deviatoric(rng, 5), np.full(5, 0.004))
    dEp, _ = pl.plastic_increment(S=S, Ep=np.zeros((5, 3, 3)), Y=np.full(5, 0.0029),
                                  mu=np.full(5, MU), d=np.zeros(5))
    work = np.einsum("eij,eij->e", S, dEp)
    conj = pl.effective_plastic_strain_increment(dEp, pl.EffectiveStrain.WORK_CONJUGATE)
    np.testing.assert_allclose(work, pl.effective_stress(S) * conj, rtol=1e-12)
