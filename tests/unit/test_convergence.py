"""Order and cost-of-accuracy fits on synthetic convergence data with known answers."""

import math

import numpy as np
import pytest

from hybrid_fx.verification.convergence import (
    GCI_SAFETY,
    needed_for,
    observed_order,
    power_fit,
    richardson,
)

H = np.array([0.1, 0.07, 0.05, 0.035])


def test_power_fit_recovers_order_and_constant():
    assert power_fit(H, 3.0 * H**1.7) == pytest.approx((1.7, 3.0))
    assert observed_order(H, -0.2 * H**2) == pytest.approx(2.0)  # sign does not matter


def test_exact_answers_have_no_order():
    assert math.isnan(observed_order(H, np.zeros(4)))


def test_needed_resolution_and_cost_follow_the_fits():
    err = 0.5 * H**1.0  # 5% at h = 0.1, 1% at h = 0.02
    wall = 2.0 * H**-4.0  # explicit 3-D: particles ~ h^-3, steps ~ h^-1
    h5, w5 = needed_for(0.05, H, err, wall)
    assert (h5, w5) == pytest.approx((0.1, 2.0e4))  # already met by the coarsest sample
    h1, w1 = needed_for(0.01, H, err, wall)
    assert h1 == pytest.approx(0.02) and w1 == pytest.approx(2.0 * 0.02**-4.0)


def test_an_error_that_does_not_fall_gives_no_answer():
    growing = 0.1 - 1e-4 * H  # larger on finer meshes: p < 0
    assert all(math.isnan(v) for v in needed_for(0.01, H, growing, H**-3))


def test_an_error_that_barely_falls_gives_an_unaffordable_answer_not_an_overflow():
    # Measured in the full report (2026-12-25): an error fitted at order ~0.001 put the
    # needed h below 1e-300 cm, whose cost h**-4 overflowed a float and stopped the report.
    barely = 0.02 * H**0.001
    h1, w1 = needed_for(0.01, H, barely, 2.0 * H**-4.0)
    assert 0.0 <= h1 < 1e-20 and w1 == math.inf


@pytest.mark.parametrize("p", [0.5, 1.0, 2.0, 3.0])
@pytest.mark.parametrize("h", [[1.0, 0.5, 0.25], [1.0, 0.7, 0.45, 0.3], [0.66, 0.6, 0.3]])
def test_richardson_recovers_order_and_limit_of_a_power_law(p, h):
    # Given f = 3 + 2 h^p at any cell-size ratios (even uneven ones), Then the order, the
    # limit 3 and the error bar 1.25 |f_finest - 3| come back to round-off.
    h = np.array(h)
    fit = richardson(h, 3.0 + 2.0 * h**p)
    assert fit.status == "converged"
    assert fit.order == pytest.approx(p, rel=1e-9)
    assert fit.extrapolated == pytest.approx(3.0, abs=1e-9)
    assert fit.error_bar == pytest.approx(GCI_SAFETY * 2.0 * h.min()**p, rel=1e-6)


def test_richardson_reads_only_the_three_finest_and_skips_failed_runs():
    # A coarse run off the power law and a failed run (nan) change nothing.
    h = np.array([2.0, 1.0, 0.8, 0.5, 0.25])
    f = 1.0 - 0.5 * h
    f[0], f[2] = 40.0, np.nan
    fit = richardson(h, f)
    assert fit.status == "converged" and fit.order == pytest.approx(1.0)
    assert fit.extrapolated == pytest.approx(1.0)


@pytest.mark.parametrize("values, status", [
    ([5.0, 5.0, 5.0], "exact"),
    ([3.0, 3.5, 3.2], "oscillating"),       # changes of opposite sign
    ([3.0, 3.0, 3.2], "stalled"),           # no change at the finest: not a trend
    ([1.0, 2.0, 2.5], "diverging"),         # the finest change is the largest
    ([3.0, 3.0 + 1e-9, 4.0], "order out of range"),
    ([1.0, 2.0, 3.149], "order out of range"),  # changes that barely shrink: order 0.2
    ([360.0, 601.0, 1009.0], "extrapolation out of range"),  # ISCL case 3's area: < 0
    ([1.0, 2.0], "too few values"),
])
def test_richardson_says_why_it_does_not_fit(values, status):
    h = [0.25, 0.5, 1.0][:len(values)]
    if values[0] == 360.0:
        h = [0.08, 0.1, 0.13]  # the measured cell sizes [cm]
    fit = richardson(h, values, bounds=(0.0, np.inf))
    assert fit.status == status
    assert (fit.status == "exact") == np.isfinite(fit.extrapolated)
    assert fit.note
