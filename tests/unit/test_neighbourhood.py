"""The neighbour lists stay complete between rebuilds (serially and under mpirun)."""

import numpy as np
from mpi4py import MPI
from scipy.spatial import cKDTree

from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import set_up
from tests.conftest import plate_scene


def missing_pairs(comm, nb, x):
    """Pairs within the kernel reach, one particle owned here, that the lists lack."""
    xl = nb.local(x)
    keys = nb.key
    gathered = comm.allgather((x, keys[: x.shape[0]]))
    xs = np.concatenate([g[0] for g in gathered])
    ks = np.concatenate([g[1] for g in gathered])
    mine = set(keys[: x.shape[0]].tolist())
    truth = {tuple(sorted((int(ks[a]), int(ks[b]))))
             for a, b in cKDTree(xs).query_pairs(nb.kernel_reach * (1 - 1e-9))
             if int(ks[a]) in mine or int(ks[b]) in mine}
    r = np.linalg.norm(xl[nb.pi] - xl[nb.pj], axis=1)
    listed = {tuple(sorted((int(keys[i]), int(keys[j]))))
              for i, j in zip(nb.pi[r < nb.kernel_reach], nb.pj[r < nb.kernel_reach],
                              strict=True)}
    return truth - listed


def test_lists_hold_every_pair_within_reach_while_bodies_fly_together_and_collide():
    # Given a plate flying at 5 km/s onto one at rest, through contact,
    # When the lists are rebuilt only once the relative displacement passes the skin,
    # Then after every step every pair within the kernel reach is listed, and some step
    # kept its lists although a particle had moved more than half the skin (the looser
    # relative bound was used, not only the largest displacement).
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    doc["bodies"][1]["velocity"]["speed"] = "5 km/s"
    sim = set_up(comm, parse_scene(doc))
    nb, integ = sim.model.nbr, sim.integrator
    kept_past_half_skin = False
    while integ.time < 0.5:
        built_before = nb.rebuilds
        integ.step()
        x = np.ascontiguousarray(integ.state()[:, :3])
        assert not comm.allreduce(len(missing_pairs(comm, nb, x)), op=MPI.MAX)
        moved = np.linalg.norm(x - nb._x_built, axis=1).max(initial=0.0)
        moved = comm.allreduce(moved, op=MPI.MAX)
        kept_past_half_skin |= nb.rebuilds == built_before and moved > 0.5 * nb.skin
    assert kept_past_half_skin
