"""The spatial halo: complete (every particle in reach) and thin (not a copy of everything)."""

import numpy as np
from mpi4py import MPI
from scipy.spatial import cKDTree

from hybrid_fx.geometry.scene_mesh import scene_mesh
from hybrid_fx.halo import SpatialHalo
from hybrid_fx.particles.lattice import build_particles
from hybrid_fx.scene import parse_scene


def plate_particles(comm):
    scene = parse_scene({
        "scene": {"end_time": 1.0}, "resolution": {"cell_size": 0.05},
        "bodies": [{"type": "plate", "material": "aluminium", "thickness": 0.1,
                    "size": [2.0, 2.0], "center": [0, 0, 0]}]})
    mesh, cell_body = scene_mesh(comm, scene)
    return build_particles(comm, mesh, cell_body, body_material=np.zeros(1, np.int32),
                           material_density=np.array([2.7]))


def test_halo_holds_every_particle_in_reach_and_only_a_thin_layer():
    comm = MPI.COMM_WORLD
    ps = plate_particles(comm)
    reach = 0.06
    halo = SpatialHalo(comm, reach=reach)
    halo.build(ps.x)
    got = halo.exchange(ps.key)
    got_x = halo.exchange(ps.x)
    # Completeness: every other rank's particle within reach of one of ours arrived.
    all_x = np.concatenate(comm.allgather(ps.x))
    all_key = np.concatenate(comm.allgather(ps.key))
    mine = np.isin(all_key, ps.key)
    if len(ps.x):
        d, _ = cKDTree(ps.x).query(all_x[~mine])
        needed = set(all_key[~mine][d < reach])
    else:
        needed = set()
    assert needed <= set(got)
    assert len(set(got)) == len(got)  # no particle twice
    total = comm.allreduce(ps.size_local)
    if comm.size == 1:
        assert halo.num_ghosts == 0
        return
    # Thinness: each halo particle is within two bins (2 sqrt(3) reach) of an owned one, and
    # the halo is a small part of the plate (a layer along the partition, not everything).
    d, _ = cKDTree(ps.x).query(got_x)
    assert d.max() <= 2 * np.sqrt(3) * reach
    assert comm.allreduce(halo.num_ghosts, op=MPI.MAX) < 0.25 * total
