"""A 20 km/s symmetric aluminium impact: the shocked lattice holds the Rankine-Hugoniot state.

Under strong uniaxial compression eq 4 alone softens against the centre sublattice's shift,
and the affine correction faded with it, so the shocked layers buckled (docs/method.md, "The
stencil's translation"): with the cells' faces as the contact, the layers behind the contact
passed through each other by the half-way time and no plateau was left to measure. 0.5 mm
cells, 1.6 cm wide, verify's 0.6 cm target; the same numbers on one rank and under
mpirun -n 2.
"""

import pytest
from mpi4py import MPI

from hybrid_fx.verification.planar import measure


@pytest.fixture(scope="module")
def planar():
    return measure(speed_km_s=20.0, cell_size_cm=0.05, width_cm=1.6, comm=MPI.COMM_WORLD)


def test_the_20_km_s_shock_state_is_within_3_percent(planar):
    # Measured (2026-12-25, 1 rank): Us -0.1%, P -0.2%, up -0.5%, jump -0.3%; before the
    # translation term the measurement found no shocked particle at all.
    assert planar["shocked_particles"] >= 200
    for key in ("shock_speed", "pressure", "particle_velocity", "jump"):
        assert abs(planar["rel_error"][key]) < 0.03, key


def test_the_shocked_density_is_within_the_wall_heated_layers_reading(planar):
    # Measured -5.8%: on this 0.6 cm target five layers qualify when the shock is half way,
    # two of them the wall-heated layers beside the contact (hot and less dense at the
    # plateau's pressure); on the 1.2 cm target of `hybrid-fx verify` it reads -0.4%.
    assert -0.08 < planar["rel_error"]["density"] < 0.01
