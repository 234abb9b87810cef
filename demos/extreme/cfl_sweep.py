"""CFL sweep: the largest stable Courant number of the time schemes on a stiff impact.

For each scheme and each Courant number the scene is run to a short end time through
:func:`hybrid_fx.solvers.run.run`, exactly as ``hybrid-fx run`` would, and the sweep records
the status ("completed" or "diverged", with the run's diagnosis), the relative energy error,
the steps and the wall time. A run is *stable* when it completes with an energy error at most
``--energy-tol``: a too-long step does not always end in a NaN here (the step bound is
recomputed from the heated state every step, so an overshoot often shrinks the next step
and the run "completes" with the energy gained), so the energy error is the test that
matters. The largest stable CFL of a scheme is the largest swept value below which every
swept value is stable.

Run (serial; under mpirun -n N only rank 0 prints):

    .venv/bin/python demos/extreme/cfl_sweep.py                      # 20 km/s, to 0.3 us
    .venv/bin/python demos/extreme/cfl_sweep.py --scene demos/extreme/meteoroid_70kms.toml \
        --end-time "0.1 us" --schemes 2a 4

``--trace`` instead follows one run (the first scheme and CFL given) step by step: the step,
the energy error, the peak compression and temperature, which shows where the energy is
gained (at 70 km/s, in the one or two steps of first contact).

Courant numbers above 1 (``--cfl 1.5 2``) bypass the scene file's limit (0 < cfl <= 1) on
purpose, to find where a scheme fails beyond the range a user can set. Units: times us,
energies Mbar cm3; the CFL is dimensionless.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import logging
import math
import platform
import shutil
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

import hybrid_fx  # noqa: F401  (sets up the DOLFINx wheel before dolfinx/petsc4py)
from hybrid_fx.model import NumericalBlowUp
from hybrid_fx.scene import Numerics, Scene, load_scene, parse_scene
from hybrid_fx.solvers.run import run

HERE = Path(__file__).resolve().parent
DEFAULT_CFL = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]


def scene_with_gap(path: Path, end_time: str, gap: str | None) -> Scene:
    """The scene file with another end time and, if given, another projectile gap (a length).

    The gap is where the free flight ends: it sets where the last free-flight steps land
    relative to the target, hence whether a step sees the target coming (docs/stability.md).
    Only ``[shield]``/``[projectile]`` scenes have it; the file is validated as usual.
    """
    if gap is None:
        return load_scene(path, end_time=end_time)
    data = tomllib.loads(path.read_text())
    if "projectile" not in data:
        raise SystemExit(f"{path}: --gaps needs a [projectile] scene")
    data["scene"]["end_time"] = end_time
    data["projectile"]["gap"] = gap
    return parse_scene(data, str(path))


#: The sweep's name for kick-drift-kick with the viscosity relaxed around each step
#: (numerics.viscosity_update = "kick").
KDK_KICK = "kdk-kick"


def scheme_label(numerics: Numerics) -> str:
    """The sweep's name of a scene's scheme: the TS scheme, or :data:`KDK_KICK`."""
    return KDK_KICK if numerics.viscosity_update == "kick" else numerics.scheme


def with_numerics(scene: Scene, *, scheme: str, cfl: float, max_steps: int,
                  viscous_safety: float | None = None) -> Scene:
    """The scene with another scheme, Courant number [-], viscous safety [-] and step cap.

    One frame at the end. ``scheme`` :data:`KDK_KICK` is kick-drift-kick with the viscosity
    in the kicks (its viscous safety is then unused); any other puts it in the rates.

    ``dataclasses.replace`` skips the scene file's validation, which is what lets a sweep
    go past cfl = 1; the output interval is set to the end time so that the run writes only
    its first and last frames (the sweep measures the integrator, not the output).
    """
    kick = scheme == KDK_KICK
    numerics = dataclasses.replace(scene.numerics, scheme="kdk" if kick else scheme, cfl=cfl,
                                   max_steps=max_steps,
                                   viscosity_update="kick" if kick else "rates",
                                   viscous_safety=(scene.numerics.viscous_safety
                                                   if viscous_safety is None else viscous_safety))
    return dataclasses.replace(scene, numerics=numerics, output_interval=scene.end_time)


def one_run(comm: MPI.Comm, scene: Scene, folder: Path) -> dict[str, Any]:
    """Run the scene into ``folder``; the summary, diverged or not (collective)."""
    t0 = time.perf_counter()
    try:
        summary = run(comm, scene, folder, progress=False)
    except NumericalBlowUp:
        # run() has written summary.json with the diagnosis before raising.
        summary = json.loads((folder / "summary.json").read_text())
    summary["sweep_wall_s"] = time.perf_counter() - t0
    return summary


def trace(comm: MPI.Comm, scene: Scene, *, every: int) -> None:
    """Step one run as run() does, printing dt [us], |dE|/E0, max rho/rho0, max theta [kK].

    The diagnostics evaluate the model at the end of each printed step; the stable-step
    bound those evaluations would add is put back, so the steps are run()'s (the neighbour
    lists may be rebuilt at other times, which changes only the round-off).
    """
    from hybrid_fx.solvers.run import set_up

    sim = set_up(comm, scene)
    integ, model = sim.integrator, sim.model

    def energy() -> float:
        integ.evaluate()  # (keeps the pending step bounds)
        return sum(model.energies(integ.state()))

    e0 = energy()
    while integ.time < scene.end_time * (1 - 1e-12):
        try:
            dt = integ.step(max_dt=scene.end_time - integ.time)
        except NumericalBlowUp as err:
            if comm.rank == 0:
                print(f"diverged at step {integ.steps + 1}: {err}")
            return
        if integ.steps % every and integ.steps > 10:
            continue
        err_e = abs(energy() - e0) / abs(e0)
        f = model.fields
        assert f is not None
        comp = comm.allreduce(float(np.max(f.rho / model.particles.rho0)), op=MPI.MAX)
        hot = comm.allreduce(float(np.max(f.temperature)), op=MPI.MAX)
        if comm.rank == 0:
            print(f"step {integ.steps:5d}  t {integ.time:.5f} us  dt {dt:.3e} us  "
                  f"|dE|/E0 {err_e:.3e}  max rho/rho0 {comp:.3f}  max theta {hot:.3g} kK")


def largest_stable(rows: list[dict[str, Any]]) -> float | None:
    """Largest swept CFL [-] stable at every gap, with every smaller one too (None: none)."""
    best = None
    for cfl in sorted({r["cfl"] for r in rows}):
        if not all(r["stable"] for r in rows if r["cfl"] == cfl):
            break
        best = cfl
    return best


def sweep_row(comm: MPI.Comm, scene: Scene, folder: Path, *, gap: str | None, tol: float
              ) -> dict[str, Any]:
    """One run of the sweep as a table row (printed as it finishes, on rank 0)."""
    s = one_run(comm, scene, folder)
    err = s["energy_rel_error"] if s["status"] == "completed" else math.nan
    row = {"scheme": scheme_label(scene.numerics), "cfl": scene.numerics.cfl,
           "viscous_safety": scene.numerics.viscous_safety, "gap": gap,
           "status": s["status"], "diagnosis": s["diagnosis"], "energy_rel_error": err,
           "steps": s["steps"], "sim_time_us": s["sim_time_us"],
           "rhs_evaluations": s["rhs_evaluations"], "wall_s": s["sweep_wall_s"],
           "particles": s["particles"]}
    row["stable"] = s["status"] == "completed" and err <= tol
    if comm.rank == 0:
        print(f"  {row['scheme']:>8s} cfl {row['cfl']:<5g} safety {row['viscous_safety']:<4g} "
              f"{gap or '':>9s} {s['status']:<10s} "
              f"dE/E {err:9.3e}  {s['steps']:6d} steps  {row['wall_s']:6.1f} s"
              + (f"  [{s['diagnosis']}]" if s["diagnosis"] else ""), flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=HERE / "meteoroid_20kms.toml",
                    help="scene file (default: the 20 km/s meteoroid)")
    ap.add_argument("--end-time", default="0.3 us",
                    help="simulated time, with a unit (default 0.3 us: past first contact "
                    "at 0.1 us and the bumper's shock)")
    ap.add_argument("--schemes", nargs="+", default=["kdk", "2a", "4"],
                    help="kdk (kick-drift-kick), kdk-kick (with the viscosity in the kicks) "
                         "and/or PETSc TS RK types (-ts_rk_type)")
    ap.add_argument("--viscous-safety", nargs="+", type=float, default=None,
                    help="viscous safety factors [-] to sweep with each CFL (default: the "
                    "scene's)")
    ap.add_argument("--plot", type=Path, default=None,
                    help="draw energy error against CFL (one line per scheme and safety)")
    ap.add_argument("--cfl", nargs="+", type=float, default=DEFAULT_CFL,
                    help="Courant numbers [-], swept in increasing order")
    ap.add_argument("--energy-tol", type=float, default=0.01,
                    help="largest relative energy error [-] of a stable run (default 1%%)")
    ap.add_argument("--max-steps", type=int, default=4000,
                    help="step cap: a run whose step collapses stops there as diverged")
    ap.add_argument("--stop-at-failure", action="store_true",
                    help="skip a scheme's larger CFL values after its first unstable run")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    ap.add_argument("--gaps", nargs="+", default=None, metavar="LENGTH",
                    help="projectile gaps to repeat each run with, e.g. '0.19 cm' '0.23 cm' "
                    "([projectile] scenes; default: the file's): a CFL counts as stable only "
                    "if it is at every gap")
    ap.add_argument("--trace", type=int, default=0, metavar="EVERY",
                    help="follow one run (first scheme, first CFL), printing the first 10 "
                    "steps and every EVERY-th after them")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    logging.basicConfig(level=logging.WARNING)
    gaps = args.gaps or [None]
    bases = {gap: scene_with_gap(args.scene, args.end_time, gap) for gap in gaps}
    if args.trace:
        trace(comm, with_numerics(bases[gaps[0]], scheme=args.schemes[0], cfl=args.cfl[0],
                                  max_steps=args.max_steps), every=args.trace)
        return
    root = Path(tempfile.mkdtemp(prefix="hfx_cfl_")) if comm.rank == 0 else None
    root = comm.bcast(root, root=0)
    rows: list[dict[str, Any]] = []
    try:
        for scheme in args.schemes:
            for safety in args.viscous_safety or [None]:
                for cfl in sorted(args.cfl):
                    for k, gap in enumerate(gaps):
                        scene = with_numerics(bases[gap], scheme=scheme, cfl=cfl,
                                              max_steps=args.max_steps, viscous_safety=safety)
                        rows.append(sweep_row(comm, scene,
                                              root / f"{scheme}_{cfl:g}_{safety}_{k}",
                                              gap=gap, tol=args.energy_tol))
                    if (args.stop_at_failure
                            and not all(r["stable"] for r in rows[-len(gaps):])):
                        break
    finally:
        comm.Barrier()
        if comm.rank == 0:
            shutil.rmtree(root, ignore_errors=True)
    if comm.rank != 0:
        return
    report(args, bases[gaps[0]], rows)


def report(args: argparse.Namespace, scene: Scene, rows: list[dict[str, Any]]) -> None:
    """Print the markdown table, each scheme's largest stable CFL and the default's margin."""
    default = Numerics()
    print(f"\nscene {scene.name} ({args.scene.name}), {rows[0]['particles']} particles, "
          f"to {scene.end_time:g} us; stable = completed with |dE|/E0 <= {args.energy_tol:g}; "
          f"{MPI.COMM_WORLD.size} rank(s), {platform.node()}, "
          f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC\n")
    gap_col = args.gaps is not None
    print("| scheme | CFL | viscous safety |" + (" gap |" if gap_col else "")
          + " status | energy error | steps | RHS evals | wall (s) | diagnosis |")
    print("|---|---|---|" + ("---|" if gap_col else "") + "---|---|---|---|---|---|")
    for r in rows:
        err = "–" if math.isnan(r["energy_rel_error"]) else f"{r['energy_rel_error']:.2e}"
        flag = "" if r["stable"] else " (not stable)"
        print(f"| {r['scheme']} | {r['cfl']:g} | {r['viscous_safety']:g} |"
              + (f" {r['gap']} |" if gap_col else "")
              + f" {r['status']}{flag} | {err} | {r['steps']} | {r['rhs_evaluations']} | "
              f"{r['wall_s']:.1f} | {r['diagnosis'] or ''} |")
    print()
    for scheme, safety in sorted({(r["scheme"], r["viscous_safety"]) for r in rows}):
        best = largest_stable([r for r in rows
                               if r["scheme"] == scheme and r["viscous_safety"] == safety])
        line = (f"{scheme} (viscous safety {safety:g}): largest stable CFL "
                f"{best if best is not None else 'none swept'}")
        if scheme == default.scheme and safety == default.viscous_safety:
            inside = best is not None and best >= default.cfl
            margin = (f"{best / default.cfl:.2f}x the default cfl {default.cfl:g}" if inside
                      else f"the default cfl {default.cfl:g} is NOT inside the stable range")
            line += f"  <- project default (scheme {default.scheme!r}): {margin}"
        print(line)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    if args.plot is not None:
        plot(args.plot, scene, rows, tol=args.energy_tol)


def plot(path: Path, scene: Scene, rows: list[dict[str, Any]], *, tol: float) -> None:
    """Energy error against CFL, one line per (scheme, viscous safety); unstable runs as x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for scheme, safety in sorted({(r["scheme"], r["viscous_safety"]) for r in rows}):
        mine = sorted((r for r in rows
                       if r["scheme"] == scheme and r["viscous_safety"] == safety),
                      key=lambda r: r["cfl"])
        ok = [r for r in mine if r["status"] == "completed"]
        line, = ax.semilogy([r["cfl"] for r in ok], [max(r["energy_rel_error"], 1e-7)
                                                    for r in ok], "o-",
                            label=(scheme if scheme == KDK_KICK
                                   else f"{scheme}, viscous safety {safety:g}"))
        bad = [r for r in mine if r["status"] != "completed"]
        if bad:
            ax.semilogy([r["cfl"] for r in bad], [0.5] * len(bad), "x", ms=9,
                        color=line.get_color())
    ax.axhline(tol, color="0.5", ls="--", lw=0.8)
    ax.text(ax.get_xlim()[0], tol * 1.15, f" stable: |dE|/E0 <= {tol:g}", color="0.4",
            fontsize=8)
    ax.set_xlabel("CFL number on the wave bound [-]")
    ax.set_ylabel("relative energy error at the end [-]")
    ax.set_title(f"{scene.name}, to {scene.end_time:g} us (x: diverged)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
