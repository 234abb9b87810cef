"""Fixtures shared by the serial and the `mpirun -n 2` runs of the suite."""

import shutil
import tempfile
from pathlib import Path

import numba
import numpy as np
import pytest
from mpi4py import MPI

import hybrid_fx  # noqa: F401  (sets up the DOLFINx wheel before dolfinx/petsc4py)
from hybrid_fx.threads import threads_per_rank

# The ranks of `mpirun -n 2 pytest` share the machine's cores, as `hybrid-fx run`'s do
# (hybrid_fx.threads): numba's OpenMP threads on an oversubscribed core spin and slow the
# whole suite. The threaded kernels' tests choose their own chunks.
numba.set_num_threads(min(numba.config.NUMBA_NUM_THREADS, threads_per_rank(MPI.COMM_WORLD.size)))


@pytest.fixture
def comm():
    return MPI.COMM_WORLD


@pytest.fixture
def shared_tmp(comm):
    """A temporary folder that every rank sees (created on rank 0, path broadcast)."""
    path = Path(tempfile.mkdtemp(prefix="hfx_")) if comm.rank == 0 else None
    path = comm.bcast(path, root=0)
    yield path
    comm.Barrier()
    if comm.rank == 0:
        shutil.rmtree(path, ignore_errors=True)


def plate_scene(**numerics):
    """Two aluminium blocks, one moving onto the other at 500 m/s: a closed system.

    The faces start 0.0334 cm apart, so that they meet (the default contact, the cells'
    faces) when eq 5 between every pair of particles, 2 h = 0.0866 cm reach, used to start
    with the 0.12 cm gap these tests' windows were set for.
    """
    return {
        "scene": {"end_time": 1.0, "name": "blocks"},
        "resolution": {"cell_size": 0.1},
        "numerics": numerics,
        "bodies": [
            {"type": "plate", "name": "target", "material": "aluminium", "thickness": 0.4,
             "size": [0.6, 0.6], "center": [0, 0, 0]},
            {"type": "plate", "name": "flyer", "material": "aluminium", "thickness": 0.4,
             "size": [0.6, 0.6], "center": [0, 0, 0.4334],
             "velocity": {"speed": "500 m/s", "direction": [0, 0, -1]}},
        ],
    }


def squeezed_state(sim, *, centre, scale, jitter, seed, momentum_spread=None):
    """The simulation's state scaled about ``centre`` by ``scale`` (per axis), jittered by
    ``jitter`` [cm], with random entropies (and random momenta of ``momentum_spread`` [cm/us]
    per unit mass if given); the random draws per rank from ``seed + rank``."""
    model = sim.model
    ps = model.particles
    y = sim.integrator.state()
    rng = np.random.default_rng(seed + sim.model.comm.rank)
    centre = np.asarray(centre)
    y[:, :3] = (centre + np.asarray(scale) * (y[:, :3] - centre)
                + rng.normal(0, jitter, (ps.size_local, 3)))
    if momentum_spread is not None:
        y[:, 3:6] = ps.mass[:, None] * rng.normal(0, momentum_spread, (ps.size_local, 3))
    y[:, 6] = model.entropy_variable(ps.mass * rng.uniform(0, 2e-3, ps.size_local))
    return y


def one_and_three_threads(range_pass, threads_pass, count, args, outputs):
    """A compiled pass run over its whole range at once and split into three thread ranges.

    ``range_pass(lo, hi, *args, *out)`` and ``threads_pass(nt, *args, *out)`` are a kernel's
    two forms, ``count`` its range (pairs or elements) and ``outputs()`` makes fresh output
    arrays. Returns (one, three): the outputs of each.
    """
    one, three = outputs(), outputs()
    range_pass(0, count, *args, *one)
    threads_pass(3, *args, *three)
    return one, three
