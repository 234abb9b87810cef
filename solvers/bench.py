"""``hybrid-fx bench``: throughput of the particle terms on a compressed BCC lattice.

Each rank count runs in its own ``mpirun`` job (a worker), so that 1 and 2 ranks are measured
the same way in one call. The lattice is a cube of hex cells (one corner particle per vertex,
one centre particle per cell) uniformly compressed by 7% and released, so that every pair
kernel, the EOS, the viscosity and the neighbour rebuilds are all exercised.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

COMPRESSION = 0.93


def _cells_for(particles: int) -> int:
    """Cells per cube edge n with (n+1)^3 + n^3 closest to ``particles``."""
    n = 1
    while (n + 2) ** 3 + (n + 1) ** 3 <= particles:
        n += 1
    return n


def worker(*, particles: int, steps: int, strength: bool = True) -> int:
    """Run the timed steps on this MPI job and print one JSON line on rank 0; collective.

    ``strength`` False times the particle terms alone (a hydrodynamic aluminium); True the
    full hybrid model (hex shear, pyramid tension, plasticity and damage on every cell).
    """
    import dolfinx.mesh
    import numpy as np
    from mpi4py import MPI

    from hybrid_fx.materials import ALUMINIUM
    from hybrid_fx.model import Dissipation, ParticleModel
    from hybrid_fx.particles.lattice import build_particles
    from hybrid_fx.solvers.integrator import Integrator

    comm = MPI.COMM_WORLD
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    n = _cells_for(particles)
    mesh = dolfinx.mesh.create_box(comm, [[0, 0, 0], [1, 1, 1]], [n, n, n],
                                   dolfinx.mesh.CellType.hexahedron,
                                   ghost_mode=dolfinx.mesh.GhostMode.none)
    nc = mesh.topology.index_map(3).size_local
    ps = build_particles(comm, mesh, np.zeros(nc, np.int32),
                         body_material=np.zeros(1, np.int32), material_density=np.array([2.7]))
    model = ParticleModel(comm, ps, [ALUMINIUM], dissipation=Dissipation(0.5, 1.0, 0.1),
                          strength=strength)
    y0 = model.initial_state(np.zeros((ps.size_local, 3)))
    y0[:, :3] *= COMPRESSION
    integ = Integrator(comm, model, y0, scheme="2a", cfl=0.3)
    for _ in range(3):  # compile and first neighbour build, not timed
        integ.step()
    comm.Barrier()
    t0 = time.perf_counter()
    rebuilds0 = model.rebuilds
    for _ in range(steps):
        integ.step()
    comm.Barrier()
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    total = comm.allreduce(ps.size_local)
    mem = comm.allreduce((rss - rss0) * 1024.0)
    halo = comm.allreduce(model.max_halo, op=MPI.MAX)
    if comm.rank == 0:
        print(json.dumps({
            "model": "hybrid" if strength else "particles",
            "ranks": comm.size, "particles": total, "steps": steps, "wall_s": wall,
            "particle_steps_per_s": total * steps / wall,
            "particle_steps_per_s_per_core": total * steps / wall / comm.size,
            "rebuilds": model.rebuilds - rebuilds0,
            "memory_bytes_per_particle": mem / total,
            "halo_particles_max": halo,
        }))
    return 0


def _mpirun() -> str:
    local = Path(sys.executable).parent / "mpirun"
    found = str(local) if local.exists() else shutil.which("mpirun")
    if found is None:
        raise RuntimeError("bench: no mpirun next to the Python interpreter or on PATH")
    return found


def measure(*, particles: int, steps: int, ranks: list[int], models: list[str]) -> dict:
    """Run the worker for each model and rank count and collect its figures."""
    rows = []
    for model, r in ((m, r) for m in models for r in ranks):
        cmd = [_mpirun(), "-n", str(r), sys.executable, "-m", "hybrid_fx.solvers.cli", "bench",
               "--worker", "--particles", str(particles), "--steps", str(steps),
               "--model", model]
        done = subprocess.run(cmd, capture_output=True, text=True, check=False,
                              env={**os.environ, "NUMBA_NUM_THREADS": "1"})
        if done.returncode != 0:
            raise RuntimeError(f"bench worker on {r} rank(s) failed:\n{done.stderr[-2000:]}")
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
    return {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
            "command": f"hybrid-fx bench --particles {particles} --steps {steps} "
                       f"--model {','.join(models)}",
            "results": rows}


def table(results: dict) -> str:
    """A plain-text table of :func:`measure`'s results."""
    lines = [f"{'model':>9} {'ranks':>5} {'particles':>9} {'steps':>5} {'wall s':>7} "
             f"{'p-steps/s':>11} {'per core':>11} {'B/particle':>10} {'halo':>7}"]
    for r in results["results"]:
        lines.append(f"{r['model']:>9} {r['ranks']:>5} {r['particles']:>9} {r['steps']:>5} "
                     f"{r['wall_s']:>7.2f} "
                     f"{r['particle_steps_per_s']:>11.3e} "
                     f"{r['particle_steps_per_s_per_core']:>11.3e} "
                     f"{r['memory_bytes_per_particle']:>10.0f} {r['halo_particles_max']:>7}")
    return "\n".join(lines)
