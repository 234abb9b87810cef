"""Piekutowski's shot with one global step and with step bins, back to back (issue 11 item 4).

Run from the repository root on an idle machine (nothing else on the cores):

    .venv/bin/python benchmarks/step_bins_shot.py                       # 0.7 mm, to 8 us
    .venv/bin/python benchmarks/step_bins_shot.py --bins 0 1 3 --end-time 1.5 --ranks 1

Each run is ``hybrid-fx run`` of the bench's shot scene (``hybrid_fx.solvers.bench.
shot_scene``) with ``[numerics] step_bins`` set; the script prints, per run, the steps, the
solve time, the energy error, the failed elements and (with bins) the particle updates
against a global step's, and writes them as JSON (--json FILE). Threads: one per rank
(``NUMBA_NUM_THREADS`` = 2 / ranks on this 2-core machine). Units: cell size in mm, times in
us and seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_shot(folder: Path, *, cell_mm: float, end_us: float, bins: int, ranks: int) -> dict:
    """One run of the shot with ``step_bins = bins``; its summary's figures."""
    from hybrid_fx.solvers.bench import shot_scene
    from hybrid_fx.solvers.study import dumps_toml

    scene = shot_scene(0.1 * cell_mm, end_us)
    scene["scene"]["end_time"] = f"{end_us} us"
    scene["numerics"] = {"step_bins": bins}
    path = folder / f"shot_bins{bins}.toml"
    path.write_text(dumps_toml(scene))
    out = folder / f"out_bins{bins}"
    bin_dir = Path(sys.executable).parent
    cmd = [str(bin_dir / "hybrid-fx"), "run", str(path), "--out", str(out), "--no-progress"]
    if ranks > 1:
        cmd = [str(bin_dir / "mpirun"), "-n", str(ranks), *cmd]
    env = {**os.environ, "NUMBA_NUM_THREADS": str(max(1, 2 // ranks))}
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"run with step_bins = {bins} failed:\n{done.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    b = s["step_bins"] or {}
    return {"step_bins": bins, "status": s["status"], "particles": s["particles"],
            "steps": s["steps"], "solve_s": s["solve_s"],
            "energy_rel_error": s["energy_rel_error"], "failed_elements": s["failed_elements"],
            "update_fraction": b.get("update_fraction", 1.0), "regroups": b.get("regroups", 0)}


def main() -> None:
    """Run the shot at each bin setting and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell-size", type=float, default=0.7, help="cell size [mm]")
    ap.add_argument("--end-time", type=float, default=8.0, help="end time [us]")
    ap.add_argument("--bins", type=int, nargs="+", default=[0, 3], help="step_bins values")
    ap.add_argument("--ranks", type=int, default=2, help="MPI ranks (default 2)")
    ap.add_argument("--json", type=Path, help="write the figures here")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="hfx_bins_") as tmp:
        for bins in args.bins:
            rows.append(run_shot(Path(tmp), cell_mm=args.cell_size, end_us=args.end_time,
                                 bins=bins, ranks=args.ranks))
            r = rows[-1]
            print(f"step_bins {bins}: {r['particles']} particles, {r['steps']} steps, "
                  f"solve {r['solve_s']:.1f} s, energy error {r['energy_rel_error']:.3e}, "
                  f"{r['failed_elements']} failed elements, updates "
                  f"{r['update_fraction']:.3f} of its steps' ({r['status']})", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
