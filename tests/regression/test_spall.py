"""Spall at the analytic threshold: a symmetric impact inside one plate (issues 3 and 12).

The upper third of a 0.6 cm aluminium plate moves down at V: the releases from both free
faces meet 0.2 cm above the lower face and put it in tension rho0 Us up (up = V/2, Us =
c0 + s up), which passes aluminium's 1.2 GPa spall stress above V = 161.6 m/s. Elements
must fail within 15% of that speed (issue 12): not at 140 m/s (-13%), and at 180 m/s (+11%)
(:func:`hybrid_fx.verification.problems.spall`; 0.5 mm cells, 1.6 cm wide, to 1.3 us).
Measured on one rank (2026-12-25, c_l = 0.05 on the bodies' own pairs, the default): 140
and 145 m/s, no failure (peak column tension +10.7% and +7.8% of the analytic); 150 m/s, 8
elements failed; 155, 160, 165 m/s, 48, 180, 208: the method's threshold lies between 145
and 150 m/s, -10% to -7% of the analytic one. (With c_l = 0.25, 2026-12-17: between 167 and
175 m/s, +3% to +8%, the tension -11% below it: the viscosity damped the releases.)
"""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.materials import ALUMINIUM
from hybrid_fx.verification.problems import spall

SPALL_STRESS = ALUMINIUM.spall_stress  # Appendix B [Mbar]


def analytic_threshold_m_s() -> float:
    """V with rho0 (c0 + s V/2) V/2 = the spall stress [m/s] (acoustic 1-D release)."""
    c0, s, rho0 = ALUMINIUM.bulk_sound_speed, ALUMINIUM.hugoniot_slope, ALUMINIUM.density
    up = (-c0 + np.sqrt(c0 * c0 + 4.0 * s * SPALL_STRESS / rho0)) / (2.0 * s)
    return 2.0 * up * 1e4


def test_the_analytic_threshold_is_aluminiums():
    assert SPALL_STRESS == pytest.approx(0.012)
    assert analytic_threshold_m_s() == pytest.approx(161.6, abs=0.1)


@pytest.mark.parametrize("speed", [140.0, 180.0])
def test_plate_spalls_within_15_percent_of_the_analytic_threshold(speed):
    threshold = analytic_threshold_m_s()
    assert 0.85 * threshold < 140.0 < threshold < 180.0 < 1.15 * threshold
    r = spall(MPI.COMM_WORLD, 0.05, speed_m_s=speed)
    assert (r["failed_elements"] > 0) == (speed > threshold)
    # Spall is a tensile failure: every element that failed did so by its normal damage
    # (eq 24; measured 72 of 72 at 180 m/s), none by melting or shear.
    assert r["failed_by_cause"]["tensile_damage"] == r["failed_elements"]
    if speed < threshold:
        # Nothing failed: the column's peak tension is the method's, within 20% of 1-D.
        assert abs(r["errors"]["tension"]) < 0.2
