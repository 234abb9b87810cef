"""The neighbour lists stay complete between rebuilds (serially and under mpirun)."""

import numpy as np
import pytest
from mpi4py import MPI
from scipy.spatial import cKDTree

from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import set_up
from tests.conftest import plate_scene


def missing_pairs(comm, nb, x):
    """Pairs within their reach (the larger of their two), one owned here, the lists lack."""
    xl = nb.local(x)
    keys = nb.key
    n = x.shape[0]
    gathered = comm.allgather((x, keys[:n], nb.reach_local[:n]))
    xs = np.concatenate([g[0] for g in gathered])
    ks = np.concatenate([g[1] for g in gathered])
    rs = np.concatenate([g[2] for g in gathered])
    mine = set(keys[:n].tolist())
    truth = {tuple(sorted((int(ks[a]), int(ks[b]))))
             for a, b in cKDTree(xs).query_pairs(nb.kernel_reach * (1 - 1e-9))
             if (int(ks[a]) in mine or int(ks[b]) in mine)
             and np.linalg.norm(xs[a] - xs[b]) < max(rs[a], rs[b]) * (1 - 1e-9)}
    r = np.linalg.norm(xl[nb.pi] - xl[nb.pj], axis=1)
    near = r < np.maximum(nb.reach_local[nb.pi], nb.reach_local[nb.pj])
    listed = {tuple(sorted((int(keys[i]), int(keys[j]))))
              for i, j in zip(nb.pi[near], nb.pj[near], strict=True)}
    return truth - listed


@pytest.mark.parametrize("flyer_thickness", [0.4, 0.25])
def test_lists_hold_every_pair_within_reach_while_bodies_fly_together_and_collide(
        flyer_thickness):
    # Given a plate flying at 5 km/s onto one at rest, through contact (a thinner flyer:
    # its cells, and so its particles' reach, smaller than the target's),
    # When the lists are rebuilt only once the relative displacement passes the skin,
    # Then after every step every pair within its reach is listed, and some step
    # kept its lists although a particle had moved more than half the skin (the looser
    # relative bound was used, not only the largest displacement).
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    doc["bodies"][1]["velocity"]["speed"] = "5 km/s"
    doc["bodies"][1]["thickness"] = flyer_thickness
    doc["bodies"][1]["center"] = [0, 0, 0.32 + 0.5 * flyer_thickness]
    sim = set_up(comm, parse_scene(doc))
    nb, integ = sim.model.nbr, sim.integrator
    reaches = np.unique(np.round(np.concatenate(comm.allgather(nb.reach_local[:nb.size_local])), 6))
    assert (len(reaches) > 1) == (flyer_thickness < 0.4)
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


def test_lists_are_kept_while_only_distant_particles_move_apart():
    # Given the blocks at rest, When every particle moves homologously (x -> (1 + e) x)
    # so that the global span of the displacements passes three skins but
    # neighbours move apart by a fraction of it, Then the lists are kept and still hold
    # every pair within reach; and when one block then slides sideways against the other
    # by more than the skin, they are rebuilt.
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    for body in doc["bodies"]:
        body["size"] = [2.0, 2.0]  # wide against the bins (0.17 cm)
    sim = set_up(comm, parse_scene(doc))
    nb = sim.model.nbr
    x0 = np.ascontiguousarray(sim.integrator.state()[:, :3])
    nb.update(x0)
    built = nb.rebuilds
    e = 0.025  # neighbours (within two bins, 0.35 cm a side) move apart by under 0.016
    x = (1 + e) * x0
    lo, hi = np.empty(3), np.empty(3)
    comm.Allreduce((x - x0).min(axis=0), lo, op=MPI.MIN)
    comm.Allreduce((x - x0).max(axis=0), hi, op=MPI.MAX)
    assert np.linalg.norm(hi - lo) > 3 * nb.skin
    assert not nb.update(x) and nb.rebuilds == built
    assert not comm.allreduce(len(missing_pairs(comm, nb, x)), op=MPI.MAX)
    slid = x.copy()
    slid[x0[:, 2] > 0.3, 0] += 1.2 * nb.skin  # the flyer (above the gap at z = 0.26)
    assert nb.update(slid) and nb.rebuilds == built + 1
    assert not comm.allreduce(len(missing_pairs(comm, nb, slid)), op=MPI.MAX)


def test_the_travel_bound_is_half_the_skin_over_the_approach_of_nearby_bodies_only():
    # Given the blocks, When the flyer approaches the target at v, Then the travel bound is
    # half the skin over v (the bodies are within the bins' width); when both fly together
    # it is set by nothing near, and far apart by the far gap over their closing speed.
    comm = MPI.COMM_WORLD
    sim = set_up(comm, parse_scene(plate_scene()))
    nb = sim.model.nbr
    x = np.ascontiguousarray(sim.integrator.state()[:, :3])
    flyer = x[:, 2] > 0.26
    v = np.zeros_like(x)
    v[flyer, 2] = -0.5
    nb.update(x, v)
    assert nb.travel_step == pytest.approx(0.5 * nb.skin / 0.5, rel=1e-12)
    v[:, 2] = -0.5
    nb.update(x, v)
    assert nb.travel_step == np.inf
    apart = x.copy()
    apart[flyer, 2] += 10 * nb.motion.width
    v[~flyer, 2] = 0.0
    nb.update(apart, v)
    gap = nb.motion.width - nb.kernel_reach + 0.5 * nb.skin
    assert nb.travel_step == pytest.approx(gap / 0.5, rel=1e-12)
