"""Symmetric aluminium plate impact at 2 km/s against the EOS's Rankine-Hugoniot state.

Runs hybrid_fx.verification.planar (as demos/planar_impact.py does) at 0.04 cm cells on
1.6 cm wide plates (~79k particles, ~25 s on one core); 1.6 cm keeps the centre column in
uniaxial strain until t_b = 0.74 us (lateral release from 0.8 cm needs ~0.8 us after
contact). Measured values (1 rank, this resolution) are quoted next to each bound; the same
run under mpirun -n 2 gives the same numbers.
"""

import pytest
from mpi4py import MPI

from hybrid_fx.verification.planar import measure


@pytest.fixture(scope="module")
def result():
    # The eq 4 kernel's own uniaxial error is what this file pins down (the default density
    # model replaces it; tests/regression/test_verify_quick.py checks that one), with the
    # contact it was measured with, eq 5 between every pair (the default contact is the
    # cells' faces: tests/regression/test_bodies_meeting_at_cell_faces.py).
    return measure(speed_km_s=2.0, cell_size_cm=0.04, width_cm=1.6, density="kernel",
                   contact_surface="particles", comm=MPI.COMM_WORLD)


def test_enough_shocked_particles(result):
    # Measured 1800 particles in the up ~ V/2 plateau of the centre column.
    assert result["shocked_particles"] >= 200


def test_particle_velocity_is_half_the_impact_speed(result):
    # Symmetric impact: the contact face, hence the shocked target, moves at V/2 (momentum
    # symmetry of equal plates). Measured -1.4% (the plateau is still forming at 0.04 cm).
    err = result["simulated"]["particle_velocity"] / (0.2 / 2) - 1.0
    assert abs(err) < 0.05


def test_kernel_density_matches_the_bcc_prediction(result):
    # DESIGN: a BCC lattice compressed by lambda along a cube axis has kernel density
    # rho0 (3/(2 + lambda^2))^(3/2). With the measured lattice stretch (0.864) the
    # prediction is 3.082 g/cm3 and the particles read 3.083 (+0.03%). 1% allows for the
    # layer-fit scatter; a change in the kernel or in the particle layout would exceed it.
    sim = result["simulated"]["density"]
    assert abs(sim / result["kernel_density_predicted"] - 1.0) < 0.01


def test_density_reads_low_as_predicted(result):
    # Kernel density against the R-H density: measured -1.8% (-2.6% with c_l = 0.25 on the
    # bodies' own pairs), the DESIGN under-read at lambda ~ 0.86. Bounds: [-4%, -1%].
    assert -0.04 < result["rel_error"]["density"] < -0.01


def test_pressure_against_rankine_hugoniot(result):
    # Measured -14.8% (-19.0% with c_l = 0.25): the EOS pressure at the 1.8% low kernel density
    # (the Hugoniot is stiff there, dlnP/dlnrho ~ 7). Bounds +-6% around the measured error;
    # a pressure at the R-H value or below -25% would mean the kernel, EOS or contact changed.
    assert -0.25 < result["rel_error"]["pressure"] < -0.13


def test_shock_speed_against_rankine_hugoniot(result):
    # Front (V/4 crossing) speed between a quarter and a half of the target: measured
    # -2.5% (-8.3% with c_l = 0.25), low because the pressure is low and the front is still
    # steepening. 15% bounds a wave travelling at the wrong speed (e.g. c0 or 2 c0).
    assert abs(result["rel_error"]["shock_speed"]) < 0.15


def test_shocked_temperature_against_rankine_hugoniot(result):
    # The shocked state below the two contact layers: measured 476 K against the EOS's
    # Rankine-Hugoniot 486 K (-2.0%; +18.5% with c_l = 0.25 on the bodies' own pairs, the
    # viscosity's entropy on top of the shock's). Below R-H is this kernel's: its pressure
    # reads 15% low (above), a weaker shock with less entropy. The two layers at the contact
    # face, where first contact's viscous heating lands, are hotter still (measured median
    # 2755 K, 5.7x, maximum 4526 K: Noh's wall heating, far above what issue 12 bounds, a
    # factor of 2). An interior far from R-H, or
    # the contact cooler than the interior, would mean the entropy accounting changed.
    s, e = result["simulated"], result["rel_error"]
    assert -0.15 < e["temperature"] < 0.35
    assert s["contact_temperature_max"] >= s["contact_temperature"] > s["temperature"]
    assert e["contact_temperature"] > 1.0
