"""Lattice-cut spheres and cylinders: cells of the requested size (issue 11), on any rank count.

The cell-size equivalent of a particle is 4 h_p / sqrt(3) (its cell's edge on a cube), with
h_p after the at-rest cap: the spacing the wave step bound uses.
"""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.diagnostics import cell_sizes_by_body
from hybrid_fx.geometry.lattice import lattice_cells
from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import set_up

BODIES = {
    "sphere": {"type": "sphere", "diameter": 1.0},
    "cylinder": {"type": "cylinder", "diameter": 0.8, "length": 1.1, "axis": [0, 0.4, 1]},
    "tube": {"type": "cylinder", "diameter": 0.84, "inner_diameter": 0.44, "length": 1.2,
             "axis": [0.3, 0, 1]},
}


def sizes(body, cell, curved="lattice"):
    doc = {"scene": {"end_time": 1.0, "name": "b"},
           "resolution": {"cell_size": cell, "curved_bodies": curved},
           "bodies": [{"name": "p", "material": "aluminium", "center": [0.1, 0, 0],
                       "velocity": {"speed": 0.5, "direction": [0, 0.6, -0.8]}, **body}]}
    sim = set_up(MPI.COMM_WORLD, parse_scene(doc))
    return sim, cell_sizes_by_body(MPI.COMM_WORLD, sim.model.particles, ["p"])["p"]


@pytest.mark.parametrize("name", list(BODIES))
@pytest.mark.parametrize("cell", [0.1, 0.06])
def test_lattice_bodies_have_cells_of_the_requested_size(name, cell):
    # Given a sphere, a tilted cylinder and a thick tube, When meshed as lattice bodies at
    # cell size h, Then the median cell is within 10% of h and the smallest within 1.3x of
    # the median (the block-structured sphere: 0.44 h and 1.9x).
    _, c = sizes(BODIES[name], cell)
    assert c["median"] == pytest.approx(cell, rel=0.10)
    assert c["median"] / c["min"] <= 1.3


def test_the_block_structured_sphere_is_finer_than_asked():
    # The reason for the lattice default: the 7-block sphere's cells at h are about half h,
    # its smallest a quarter.
    _, c = sizes(BODIES["sphere"], 0.1, curved="blocks")
    assert c["median"] < 0.6 * 0.1 and c["median"] / c["min"] > 1.3


@pytest.mark.parametrize("radius", [3.3, 5.0, 7.0, 7.5, 10.0, 14.0, 20.0])
def test_a_body_diagonal_first_leads_with_fewer_particles_than_a_lattice_axis(radius):
    # Given a lattice sphere of radius R cells, When it is seen along a body diagonal (the
    # orientation the meshes use, along the velocity) and along a lattice axis, Then fewer
    # particles lie within a quarter cell of the front along the diagonal: the first
    # contact is a small terrace, not the flat (100) facet.
    vertices, cells = lattice_cells(lambda p: np.einsum("ij,ij->i", p, p) < radius**2,
                                    np.full(3, radius), np.ones(3))
    points = np.vstack([vertices, vertices[cells].mean(axis=1)])

    def leading(direction):
        ahead = points @ direction
        return np.count_nonzero(ahead > ahead.max() - 0.25)

    assert leading(np.ones(3) / np.sqrt(3)) < leading(np.array([0.0, 0.0, 1.0]))


def test_a_lattice_sphere_has_a_body_diagonal_along_its_velocity():
    # Given the meshed sphere moving along (0, 0.6, -0.8), Then its front particles are
    # those of a lattice seen along a body diagonal: few (at most 21 within a quarter cell
    # for R up to 20 cells, above), where a lattice axis would put 25 or more.
    comm = MPI.COMM_WORLD
    sim, _ = sizes(BODIES["sphere"], 0.1)
    ahead = np.concatenate(comm.allgather(sim.model.particles.x @ np.array([0, 0.6, -0.8])))
    assert np.count_nonzero(ahead > ahead.max() - 0.25 * 0.1) < 25
