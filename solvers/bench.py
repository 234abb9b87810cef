"""``hybrid-fx bench``: throughput on a compressed lattice, and the time to solution of a shot.

Each (ranks, threads) combination runs in its own ``mpirun`` job (a worker), so that they are
all measured the same way in one call. The lattice is a cube of hex cells (one corner
particle per vertex, one centre particle per cell) uniformly compressed by 7% and released,
so that every pair kernel, the EOS, the viscosity and the neighbour rebuilds are exercised;
it steps with the default numerics (:class:`hybrid_fx.scene.Numerics`).

The shot is Piekutowski's debris-cloud experiment (a 9.53 mm aluminium sphere at 6.7 km/s on
a 2.0 mm aluminium plate, here 30 x 30 mm), run with ``hybrid-fx run`` to its end time: the
time to solution of a real impact, which the lattice cannot show (step bounds, contact,
failure, neighbour rebuilds of a spreading debris cloud). ``benchmarks/side_by_side.py``
runs the same shot in LAMMPS beside it.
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


#: Piekutowski's shot: plate thickness and side, sphere diameter [cm], impact speed [cm/us].
SHOT_PLATE = (0.20, 3.0)
SHOT_SPHERE_DIAMETER = 0.953
SHOT_SPEED = 0.67


def shot_scene(cell_size: float, after_contact: float) -> dict:
    """The shot's scene (a mapping as a scene file holds) at a cell size [cm].

    ``after_contact`` is the simulated time after the sphere's surface reaches the plate [us]
    (as benchmarks/lammps counts it). The sphere starts two cells and 0.25 mm above the plate
    (a lattice sphere's outer particles lie up to 0.87 cells outside its surface, and the
    contact kernel reaches 0.87 cells), and the end time adds that flight.
    """
    thickness, side = SHOT_PLATE
    gap = 2.0 * cell_size + 0.025
    end = after_contact + gap / SHOT_SPEED
    return {"scene": {"name": "piekutowski", "end_time": end},
            "output": {"interval": end / 8}, "resolution": {"cell_size": cell_size},
            "bodies": [{"name": "plate", "type": "plate", "material": "aluminium",
                        "thickness": thickness, "size": [side, side],
                        "center": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]},
                       {"name": "projectile", "type": "sphere", "material": "aluminium",
                        "diameter": SHOT_SPHERE_DIAMETER,
                        "center": [0.0, 0.0, 0.5 * thickness + gap + 0.5 * SHOT_SPHERE_DIAMETER],
                        "velocity": {"speed": SHOT_SPEED, "direction": [0.0, 0.0, -1.0]}}]}


def shot_scene_file(folder: Path, *, cell_size: str, end_time: str) -> Path:
    """Write :func:`shot_scene` (TOML) into folder as ``piekutowski.toml``; returns its path.

    Args:
        folder: Where to write the file.
        cell_size: Cell size, a length with its unit ("0.5 mm").
        end_time: Simulated time after the sphere's surface reaches the plate, with its unit.
    """
    from hybrid_fx.solvers.study import dumps_toml
    from hybrid_fx.units import Dimension, parse_quantity

    scene = shot_scene(parse_quantity(cell_size, Dimension.LENGTH),
                       parse_quantity(end_time, Dimension.TIME))
    path = folder / "piekutowski.toml"
    path.write_text(dumps_toml(scene))
    return path


def worker(*, particles: int, steps: int, strength: bool = True) -> int:
    """Run the timed steps on this MPI job and print one JSON line on rank 0; collective.

    ``strength`` False times the particle terms alone (a hydrodynamic aluminium); True the
    full hybrid model (hex shear, pyramid tension, plasticity and damage on every cell).
    """
    import dolfinx.mesh
    import numba
    import numpy as np
    from mpi4py import MPI

    from hybrid_fx.materials import ALUMINIUM
    from hybrid_fx.model import Dissipation, ParticleModel
    from hybrid_fx.particles.lattice import build_particles
    from hybrid_fx.scene import Numerics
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
    num = Numerics()
    model = ParticleModel(comm, ps, [ALUMINIUM], strength=strength, density=num.density,
                          dissipation=Dissipation.of(num),
                          viscosity_update=num.viscosity_update)
    y0 = model.initial_state(np.zeros((ps.size_local, 3)))
    y0[:, :3] *= COMPRESSION
    integ = Integrator(comm, model, y0, scheme=num.scheme, cfl=num.cfl,
                       viscous_safety=num.viscous_safety)
    for _ in range(3):  # compile and first neighbour build, not timed
        integ.step()
    comm.Barrier()
    t0 = time.perf_counter()
    rebuilds0, evaluations0 = model.rebuilds, model.evaluations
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
            "model": "hybrid" if strength else "particles", "scheme": num.scheme,
            "ranks": comm.size, "threads": numba.get_num_threads(), "particles": total,
            "steps": steps, "evaluations": model.evaluations - evaluations0, "wall_s": wall,
            "particle_steps_per_s": total * steps / wall,
            "particle_steps_per_s_per_core":
                total * steps / wall / (comm.size * numba.get_num_threads()),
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


def _combinations(ranks: list[int], threads: list[int]) -> list[tuple[int, int]]:
    """(ranks, threads per rank) pairs that fit the cores this process may use."""
    from hybrid_fx.threads import available_cores

    cores = available_cores()
    return [(r, t) for r in ranks for t in threads if r * t <= cores]


def fastest(runs: list[dict]) -> dict:
    """The run with the highest throughput, with every run's throughput beside it.

    A shared machine only ever slows a run down, so the fastest of a few is the one the
    code's own cost set; the spread says how noisy the machine was.
    """
    best = max(runs, key=lambda r: r["particle_steps_per_s"])
    return {**best, "repeats": len(runs),
            "particle_steps_per_s_runs": [r["particle_steps_per_s"] for r in runs]}


def measure(*, particles: int, steps: int, ranks: list[int], threads: list[int],
            models: list[str], repeats: int = 1) -> dict:
    """Run the worker ``repeats`` times for each model, rank and thread count; the fastest."""
    rows = []
    for model, (r, t) in ((m, c) for m in models for c in _combinations(ranks, threads)):
        cmd = [_mpirun(), "-n", str(r), sys.executable, "-m", "hybrid_fx.solvers.cli", "bench",
               "--worker", "--particles", str(particles), "--steps", str(steps),
               "--model", model]
        runs = []
        for _ in range(repeats):
            done = subprocess.run(cmd, capture_output=True, text=True, check=False,
                                  env={**os.environ, "NUMBA_NUM_THREADS": str(t)})
            if done.returncode != 0:
                raise RuntimeError(f"bench worker on {r} rank(s) x {t} thread(s) failed:\n"
                                   f"{done.stderr[-2000:]}")
            runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
        rows.append(fastest(runs))
    return {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
            "command": f"hybrid-fx bench --particles {particles} --steps {steps} "
                       f"--repeats {repeats} "
                       f"--model {','.join(models)} --ranks {','.join(map(str, ranks))} "
                       f"--threads {','.join(map(str, threads))}",
            "results": rows}


def shot(*, cell_size: str, end_time: str, ranks: int, threads: int,
         viscosity_update: str | None = None) -> dict:
    """Run the shot with ``hybrid-fx run`` on ``ranks`` x ``threads``; its time to solution.

    ``viscosity_update`` overrides ``numerics.viscosity_update`` (default: the scene's).
    Returns the wall time of the whole command [s] (start-up, meshing and output included)
    and the run's own figures from summary.json.
    """
    import tempfile

    with tempfile.TemporaryDirectory(prefix="hfx_shot_") as tmp:
        folder = Path(tmp)
        scene = shot_scene_file(folder, cell_size=cell_size, end_time=end_time)
        cmd = [_mpirun(), "-n", str(ranks), sys.executable, "-m", "hybrid_fx.solvers.cli",
               "run", str(scene), "--out", str(folder / "out"), "--no-progress"]
        if viscosity_update is not None:
            cmd += ["--viscosity-update", viscosity_update]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, check=False,
                              env={**os.environ, "NUMBA_NUM_THREADS": str(threads)})
        wall = time.perf_counter() - t0
        if done.returncode != 0:
            raise RuntimeError(f"bench shot failed:\n{done.stderr[-2000:]}")
        summary = json.loads((folder / "out" / "summary.json").read_text())
    keep = ("particles", "steps", "rhs_evaluations", "sim_time_us", "solve_s", "setup_s",
            "energy_rel_error", "failed_elements", "scheme", "cfl", "viscous_safety",
            "viscosity_update", "steps_set_by")
    return {"ranks": ranks, "threads": threads, "cell_size": cell_size, "end_time": end_time,
            "command_wall_s": wall, **{k: summary[k] for k in keep}}


def table(results: dict) -> str:
    """A plain-text table of :func:`measure`'s results (and the shot's, if there)."""
    lines = [f"{'model':>9} {'ranks':>5} {'threads':>7} {'particles':>9} {'steps':>5} "
             f"{'wall s':>7} {'p-steps/s':>11} {'per core':>11} {'B/particle':>10} {'halo':>7}"
             f" {'slowest run':>11}"]
    for r in results["results"]:
        lines.append(f"{r['model']:>9} {r['ranks']:>5} {r['threads']:>7} {r['particles']:>9} "
                     f"{r['steps']:>5} "
                     f"{r['wall_s']:>7.2f} "
                     f"{r['particle_steps_per_s']:>11.3e} "
                     f"{r['particle_steps_per_s_per_core']:>11.3e} "
                     f"{r['memory_bytes_per_particle']:>10.0f} {r['halo_particles_max']:>7}"
                     f" {min(r['particle_steps_per_s_runs']):>11.3e}")
    if "shot" in results:
        r = results["shot"]
        lines.append(f"shot (Piekutowski, {r['cell_size']} cells, {r['particles']} particles, "
                     f"{r['ranks']} rank(s) x {r['threads']} thread(s)): {r['sim_time_us']:.3g} "
                     f"us in {r['command_wall_s']:.1f} s ({r['solve_s']:.1f} s stepping, "
                     f"{r['steps']} steps, energy error {r['energy_rel_error']:.2e})")
    return "\n".join(lines)
