"""A 20 km/s symmetric aluminium impact: the shocked lattice holds the Rankine-Hugoniot state.

Under strong uniaxial compression eq 4 alone softens against the centre sublattice's shift,
and the affine correction faded with it, so the shocked layers buckled (docs/method.md, "The
stencil's translation"): with the cells' faces as the contact, the layers behind the contact
passed through each other by the half-way time and no plateau was left to measure. With
c_l = 0.05 on every pair the lattice next to the contact buckled again at 0.45-0.48 mm; the
first contact's damping (c_l = 0.25 on eq 5's pairs, the default) holds it (docs/method.md,
"The linear viscosity at 0.05"). 0.5 mm cells, `hybrid-fx verify`'s 1.2 cm target 2 cm
wide (on a 0.6 cm target the plateau when the shock is half way is five layers, two of
them wall-heated, and still ringing: P -4.7%); the same numbers on one rank and under
mpirun -n 2.
"""

import pytest
from mpi4py import MPI

from hybrid_fx.verification.planar import measure


@pytest.fixture(scope="module")
def planar():
    return measure(speed_km_s=20.0, cell_size_cm=0.05, width_cm=2.0, target_cm=1.2,
                   comm=MPI.COMM_WORLD)


def test_the_20_km_s_shock_state_is_within_3_percent(planar):
    # Measured (2026-12-25, 1 rank): Us -0.9%, up -0.0%, P -0.0%, rho +0.0%, jump -0.9%;
    # before the translation term the measurement found no shocked particle at all.
    assert planar["shocked_particles"] >= 200
    for key in ("shock_speed", "pressure", "particle_velocity", "density", "jump"):
        assert abs(planar["rel_error"][key]) < 0.03, key


def test_the_shocked_interior_is_within_20_percent_of_its_rankine_hugoniot_temperature(
        planar):
    # Issue 12's bound. Measured -1.6%; the two contact layers 2.14x R-H (Noh's wall
    # heating: issue 12 asks 2x; 1.8-2.2x from 0.5 to 0.35 mm in docs/verification.md).
    e = planar["rel_error"]
    assert abs(e["temperature"]) < 0.2
    assert 0.5 < e["contact_temperature"] < 1.5
