"""Elastic wave speeds of the hybrid model: uniaxial strain and a slender bar (issue 3).

A velocity step inside one aluminium body (the upper half set moving at 20 m/s towards the
lower half: a Riemann problem with no gap to close) launches an elastic compression wave; its
speed is the distance between two planes over the difference of the times at which their mean
particle velocity reaches the plateau (V/2): the mean first crossing of 30% to 70% of it
(``front_arrival``). The measurement is
:func:`hybrid_fx.verification.problems.elastic_wave` (also run by ``hybrid-fx verify``); the
geometry of each case is described there. Linear viscosity off: the pulse is elastic.
The front spreads as it runs (dispersion), so its levels lag the long-wave speed, which the
bodies' fundamental modes read (:func:`hybrid_fx.verification.problems.elastic_mode`).
"""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.materials import ALUMINIUM
from hybrid_fx.verification.problems import elastic_mode, elastic_wave

K, G, RHO = ALUMINIUM.bulk_modulus, ALUMINIUM.shear_modulus, ALUMINIUM.density


#: The analytic speeds, written out here apart from the problems' own.
ANALYTIC = {"uniaxial": np.sqrt((K + 4 / 3 * G) / RHO),  # 6.51 km/s
            "bar": np.sqrt(9 * K * G / (3 * K + G) / RHO)}  # sqrt(E/rho), 5.20 km/s


# Uniaxial: 0.5 mm cells, 1.6 cm wide; particles alone would give sqrt(K/rho). Measured
# -1.6% (-1.5% to -2.1% over CFL 0.36-0.44). Bar: a 2 mm square bar, 5 cm long, 0.5 mm
# cells. Measured -1.3% (+0.9%, -0.8%, -1.3% at 0.7, 0.4, 0.33 mm).
@pytest.mark.parametrize("geometry", ["uniaxial", "bar"])
def test_a_steps_front_travels_at_the_waves_speed(geometry):
    r = elastic_wave(MPI.COMM_WORLD, 0.05, geometry=geometry)
    assert r["expected_speed"] == pytest.approx(ANALYTIC[geometry])
    assert abs(r["errors"]["speed"]) < 0.03


# Uniaxial: the 1.2 cm plate's free-free fundamental (24 cells through it at 0.5 mm)
# reverses at a quarter period L / 2c; particles alone would give sqrt(K/rho), 18% slow.
# Measured -0.27% (-1.18%, -0.39%, -0.73%, +0.31% at 1, 0.8, 0.6, 0.4 mm), where the step's
# front reads about -2% (its levels lag as it spreads). Bar: the 5 cm bar's fundamental,
# 0.5 mm cells: measured -0.08% (+0.84% at 0.7 mm, -0.08% at 0.4 mm); the step's front
# reads -1.3% at 0.5 mm.
@pytest.mark.parametrize(("geometry", "bound"), [("uniaxial", 0.01), ("bar", 0.005)])
def test_a_bodys_fundamental_reads_the_long_wave_speed(geometry, bound):
    r = elastic_mode(MPI.COMM_WORLD, 0.05, geometry=geometry)
    assert r["expected_speed"] == pytest.approx(ANALYTIC[geometry])
    assert abs(r["errors"]["speed"]) < bound
