"""hybrid-fx against LAMMPS (MACHDYN) on Piekutowski's shot, back to back, at equal particle counts.

Run from the repository root on an idle machine (nothing else on the cores):

    .venv/bin/python benchmarks/side_by_side.py                  # 2 ranks each, to 8 us
    .venv/bin/python benchmarks/side_by_side.py --end-time 2 --spacing 0.5

LAMMPS installs itself into benchmarks/.venv-lammps on first use (benchmarks/lammps/
run_lammps.sh: the PyPI wheel lammps[mpi], MACHDYN's total-Lagrangian SPH with Hertz contact
between the bodies). Our cell size is chosen so that our particle count is within 10% of
LAMMPS's (a BCC lattice has two particles per cell, LAMMPS's simple cubic one), by building
the mesh at a few trial sizes. Both runs go to the same end time on the same number of
ranks; the script prints both wall times, their ratio, the particle counts and the energy
figures, and writes them as JSON (--json FILE). Units: times in us and seconds, lengths in
mm on the command line.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def lammps_count(spacing_mm: float) -> int:
    """LAMMPS's particle count at this lattice spacing (make_input.py computes it)."""
    done = subprocess.run([sys.executable, str(HERE / "lammps" / "make_input.py"), "--spacing",
                           str(spacing_mm), "--count-only"], capture_output=True, text=True,
                          check=True)
    return int(done.stdout.split()[-1])


def our_count(cell_mm: float) -> int:
    """Our particle count at this cell size: vertices plus cells of the shot's mesh."""
    from mpi4py import MPI

    import hybrid_fx  # noqa: F401  (sets up the DOLFINx wheel)
    from hybrid_fx.geometry.scene_mesh import scene_mesh
    from hybrid_fx.scene import load_scene
    from hybrid_fx.solvers.bench import shot_scene_file

    folder = HERE / "out"
    folder.mkdir(exist_ok=True)
    scene = load_scene(shot_scene_file(folder, cell_size=f"{cell_mm} mm", end_time="1 us"))
    mesh, _ = scene_mesh(MPI.COMM_SELF, scene)
    return mesh.topology.index_map(0).size_global + mesh.topology.index_map(3).size_global


def matching_cell(target: int) -> tuple[float, int]:
    """A cell size [mm] whose particle count is within 5% of target (secant on log-log)."""
    cell = 0.5
    count = our_count(cell)
    for _ in range(8):
        if abs(count / target - 1.0) < 0.05:
            break
        cell *= (count / target) ** (1.0 / 3.0)  # N ~ cell^-3
        count = our_count(cell)
    return cell, count


def run_ours(cell_mm: float, end_us: float, ranks: int, viscosity_update: str) -> dict:
    """``hybrid-fx bench --only-shot``: the run's own figures and the command's wall time."""
    cmd = [str(ROOT / ".venv" / "bin" / "hybrid-fx"), "bench", "--only-shot", "--json",
           "--shot-cell-size", f"{cell_mm} mm", "--shot-end-time", f"{end_us} us",
           "--shot-ranks", str(ranks), "--shot-viscosity-update", viscosity_update]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(done.stdout)["shot"]


def run_lammps(spacing_mm: float, end_us: float, ranks: int) -> dict:
    """benchmarks/lammps/run_lammps.sh, timed here; steps and particles from its log."""
    log = HERE / "out" / "lammps_side_by_side.log"
    cmd = ["bash", str(HERE / "lammps" / "run_lammps.sh"), "--spacing", str(spacing_mm),
           "--end-time", str(end_us), "--np", str(ranks), "--log", str(log)]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"LAMMPS failed:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    text = log.read_text()
    # The input runs in chunks (erosion between them): one "Loop time" line per chunk.
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps", text)
    loop_s = sum(float(t) for t, _ in loops)
    steps = sum(int(n) for _, n in loops)
    total = re.findall(r"^PARTICLES sphere \d+ plate \d+ total (\d+)", text, re.M)
    atoms = int(total[-1]) if total else -1
    return {"command_wall_s": wall, "loop_s": loop_s, "steps": steps, "particles": atoms,
            "ranks": ranks, "spacing_mm": spacing_mm, "end_time_us": end_us}


def main() -> int:
    """Match the particle counts, run both codes, print and write their figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.4, help="LAMMPS lattice [mm]")
    ap.add_argument("--end-time", type=float, default=8.0, help="simulated time [us]")
    ap.add_argument("--ranks", type=int, default=2, help="MPI ranks for each code")
    ap.add_argument("--viscosity-update", default="rates",
                    help="our numerics.viscosity_update, or several comma-separated (each "
                         "run in turn, then LAMMPS once)")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = ap.parse_args()
    updates = args.viscosity_update.split(",")
    target = lammps_count(args.spacing)
    cell, count = matching_cell(target)
    print(f"particles: LAMMPS {target} at {args.spacing} mm; hybrid-fx {count} at "
          f"{cell:.4g} mm cells", flush=True)
    ours = {}
    for update in updates:
        ours[update] = run = run_ours(cell, args.end_time, args.ranks, update)
        print(f"hybrid-fx (viscosity in the {update}): {run['sim_time_us']:.3g} us in "
              f"{run['command_wall_s']:.1f} s ({run['steps']} steps, energy error "
              f"{run['energy_rel_error']:.2e}, {run['failed_elements']} failed elements)",
              flush=True)
    theirs = run_lammps(args.spacing, args.end_time, args.ranks)
    print(f"LAMMPS:    {args.end_time:.3g} us in {theirs['command_wall_s']:.1f} s "
          f"({theirs['steps']} steps)")
    ratios = {u: run["command_wall_s"] / theirs["command_wall_s"] for u, run in ours.items()}
    for update, ratio in ratios.items():
        print(f"time to solution, hybrid-fx (viscosity in the {update}) / LAMMPS: {ratio:.3f}")
    if args.json is not None:
        first = updates[0]
        args.json.write_text(json.dumps({"hybrid_fx": ours[first], "lammps": theirs,
                                         "ratio": ratios[first], "hybrid_fx_by_update": ours,
                                         "ratio_by_update": ratios}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
