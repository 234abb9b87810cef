"""Bodies that meet at their cells' faces (numerics.contact_surface = "cell_faces").

Two measurements that eq 5 between every pair of particles gets wrong (docs/method.md,
docs/elements.md), with the option: the symmetric aluminium impact at 2 km/s against the
EOS's Rankine-Hugoniot state, and a free 2 mm flyer's spall threshold against the analytic
one, rho0 (c0 + s V/2) V/2 = 1.2 GPa at 161.6 m/s. 0.5 mm cells, 1.6 cm wide; the same
numbers on one rank and under mpirun -n 2.
"""

import pytest
from mpi4py import MPI

from hybrid_fx.verification.planar import measure
from hybrid_fx.verification.problems import spall

THRESHOLD_M_S = 161.6  # the analytic spall threshold of the 2 mm flyer (docs/elements.md)


@pytest.fixture(scope="module")
def planar():
    return measure(speed_km_s=2.0, cell_size_cm=0.05, width_cm=1.6,
                   contact_surface="cell_faces", comm=MPI.COMM_WORLD)


def test_the_2_km_s_shock_state_is_within_4_percent(planar):
    # Measured (2026-12-22): Us +1.3%, P -2.2%, rho -0.7%, up -0.4%; with eq 5 between
    # every pair -7.8%, -14.2%, -1.8%, -5.2% (the faces creep and the shock forms slowly).
    for key in ("shock_speed", "pressure", "density", "particle_velocity"):
        assert abs(planar["rel_error"][key]) < 0.04, key


def test_the_contact_layers_are_not_heated_by_creeping_faces(planar):
    # The two face layers' median temperature: measured 2.54x R-H (6.4x with eq 5 between
    # every pair; a velocity step inside one plate, no contact at all, reads 2.3x).
    assert planar["simulated"]["contact_temperature"] < 3.2 * planar["rankine_hugoniot"][
        "temperature"]


@pytest.mark.parametrize("speed, fails", [(0.90 * THRESHOLD_M_S, False),
                                          (1.10 * THRESHOLD_M_S, True)])
def test_a_free_flyer_spalls_within_15_percent_of_the_analytic_threshold(speed, fails):
    # Measured (2026-12-25, c_l = 0.05 on the bodies' own pairs and 0.25 on eq 5's, the
    # default): no element fails at 145 (the first case), 150 and 155 m/s, the column's
    # peak tension +2.6%, +0.1%, -0.7% of the analytic; 16 elements fail at 160 m/s, all by
    # tension: the threshold lies at -4.1% to -1.0%. With c_l = 0.25 on every pair no
    # element failed up to 180 m/s and the tension read 9-12% under the analytic (the
    # viscosity damped the releases): the threshold was +11% to +13%. With eq 5 between
    # every pair the flyer's pulse is a long soft ramp: at 200 m/s its tension read 0.49 GPa
    # of 1.49 and nothing failed.
    r = spall(MPI.COMM_WORLD, 0.05, speed_m_s=speed, free_flyer=True,
              contact_surface="cell_faces")
    assert (r["failed_elements"] > 0) == fails
    if fails:
        assert r["failed_by_cause"]["tensile_damage"] == r["failed_elements"]
    else:
        assert abs(r["errors"]["tension"]) < 0.1
