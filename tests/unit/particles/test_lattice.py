"""BCC particles on gmsh hex meshes: masses, counts, reference neighbours (any rank count)."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.geometry.scene_mesh import scene_mesh
from hybrid_fx.particles.lattice import CENTRE, CORNER, build_particles, morton_order
from hybrid_fx.scene import parse_scene


def sphere_on_plate(cells=2):
    return parse_scene({
        "scene": {"end_time": 1.0},
        "resolution": {"cells_through_thinnest": cells},
        "bodies": [
            {"type": "plate", "material": "aluminium", "thickness": 0.127,
             "size": [1.5, 1.2], "center": [0, 0, 0], "normal": [0, 0.6, 0.8]},
            {"type": "sphere", "material": "aluminium", "diameter": 0.5,
             "center": [0, 0, 0.6]},
        ]})


@pytest.fixture(scope="module")
def particles():
    comm = MPI.COMM_WORLD
    scene = sphere_on_plate()
    mesh, cell_body = scene_mesh(comm, scene)
    ps = build_particles(comm, mesh, cell_body, body_material=np.zeros(2, np.int32),
                         material_density=np.array([2.7]))
    ncells = mesh.topology.index_map(3).size_global
    nverts = mesh.topology.index_map(0).size_global
    return ps, ncells, nverts


def test_each_body_has_density_times_analytic_volume(particles):
    # Given the default-like resolution, Then mass = rho0 V within 1% (the sphere is scaled
    # to its analytic volume, the plate is exact), summed over all ranks.
    ps, _, _ = particles
    comm = MPI.COMM_WORLD
    plate = comm.allreduce(ps.mass[ps.body == 0].sum())
    ball = comm.allreduce(ps.mass[ps.body == 1].sum())
    assert plate == pytest.approx(2.7 * 0.127 * 1.5 * 1.2, rel=1e-10)
    assert ball == pytest.approx(2.7 * 4 / 3 * math.pi * 0.25**3, rel=1e-2)


def test_one_particle_per_vertex_and_per_cell(particles):
    ps, ncells, nverts = particles
    comm = MPI.COMM_WORLD
    assert comm.allreduce(ps.size_local) == ncells + nverts
    assert comm.allreduce(int(np.count_nonzero(ps.kind == CENTRE))) == ncells
    # Each cell is a reference neighbour of its 8 corners: the corners' counts add to 8 cells.
    assert comm.allreduce(ps.nhat[ps.kind == CORNER].sum()) == 8 * ncells
    keys = np.concatenate(comm.allgather(ps.key))
    assert len(np.unique(keys)) == len(keys)  # rank-independent ids, no duplicates


def test_bcc_mass_split(particles):
    # A centre particle holds half its cell's mass; the corners share the other half.
    ps, _, _ = particles
    comm = MPI.COMM_WORLD
    centre = comm.allreduce(ps.mass[ps.kind == CENTRE].sum())
    total = comm.allreduce(ps.mass.sum())
    assert centre == pytest.approx(0.5 * total, rel=1e-12)


def test_radius_is_half_the_rest_distance_on_a_regular_plate(particles):
    # The plate's cells are cubes of edge t/2 here: 2 h = sqrt(3)/2 * edge for every particle.
    ps, _, _ = particles
    sel = ps.body == 0
    edge = 0.127 / 2
    np.testing.assert_allclose(ps.h[sel], np.sqrt(3) / 4 * edge, rtol=0.03)


def test_morton_order_keeps_every_aligned_block_of_a_grid_together():
    # Given the 64 points of a 4 x 4 x 4 grid in shuffled order, When sorted along the
    # Z-curve, Then each aligned 2 x 2 x 2 block is 8 consecutive points, and the blocks
    # follow each other in the Z-order of the 2 x 2 x 2 grid of blocks.
    grid = np.stack(np.meshgrid(*(np.arange(4.0),) * 3, indexing="ij"), -1).reshape(-1, 3)
    shuffled = grid[np.random.default_rng(3).permutation(64)]
    ordered = shuffled[morton_order(shuffled)]
    blocks = (ordered // 2).astype(int).reshape(8, 8, 3)
    assert all(len({tuple(b) for b in block}) == 1 for block in blocks)
    first = blocks[:, 0]
    np.testing.assert_array_equal(first, [[a, b, c] for a in (0, 1) for b in (0, 1)
                                          for c in (0, 1)])
    assert morton_order(np.zeros((0, 3))).size == 0
    np.testing.assert_array_equal(morton_order(np.ones((3, 3))), [0, 1, 2])  # ties keep order


def test_a_centre_and_its_corners_are_close_in_memory(particles):
    # Given the particles of a rank (numbered along the Z-curve), Then a centre particle's
    # owned corners sit a median of under 5% of the rank's particles away in the local
    # numbering (the mesh's order, corners then centres, put them about half of it away).
    ps, _, _ = particles
    index = {int(k): i for i, k in enumerate(ps.key)}
    gaps = [abs(i - index[int(k)]) for i in np.flatnonzero(ps.kind == CENTRE)
            for k in ps.ref_keys[i] if int(k) in index]
    assert gaps
    assert np.median(gaps) < 0.05 * ps.size_local
