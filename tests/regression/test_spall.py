"""Spall at the analytic threshold: a symmetric impact inside one plate (issue 3).

The upper third of a 0.6 cm aluminium plate moves down at V: the releases from both free
faces meet 0.2 cm above the lower face and put it in tension rho0 Us up (up = V/2), which
passes aluminium's 1.2 GPa spall stress above V = 165 m/s. Elements must fail just above
that speed and not just below it (:func:`hybrid_fx.verification.problems.spall`; 0.5 mm
cells, 1.6 cm wide, to 1.3 us). Measured on one rank: 150 m/s, peak tension 0.98 GPa
against 1.11 analytic (-12%), no failure; 200 m/s (1.49 GPa analytic), 100 elements failed.
"""

import pytest
from mpi4py import MPI

from hybrid_fx.verification.problems import spall

SPALL_STRESS = 0.012  # aluminium, Appendix B [Mbar]


@pytest.mark.parametrize("speed", [150.0, 200.0])
def test_plate_spalls_above_the_spall_stress_and_not_below(speed):
    r = spall(MPI.COMM_WORLD, 0.05, speed_m_s=speed)
    above = r["analytic"] > SPALL_STRESS
    assert above == (speed == 200.0)  # the analytic threshold (165 m/s) lies between
    assert (r["failed_elements"] > 0) == above
    if not above:
        # Nothing failed: the column's peak tension is the method's, within 20% of 1-D.
        assert abs(r["errors"]["tension"]) < 0.2
