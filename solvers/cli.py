"""Command line: ``hybrid-fx run SCENE``, ``analyze OUT``, ``study STUDY``, ``verify``, ``bench``.

User mistakes (bad scene, existing output folder) print one clear line and exit with 2, with
no traceback; a numerical blow-up exits with 3 after writing what it could.
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
from pathlib import Path

EXIT_USER_ERROR = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130  # stopped by SIGINT/SIGTERM; the last frame and the summary are written

log = logging.getLogger("hybrid_fx")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hybrid-fx", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scene file")
    r.add_argument("scene", type=Path, help="scene file (TOML)")
    r.add_argument("--out", type=Path, default=None,
                   help="output folder (default: out/<scene name>, numbered if taken)")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the files of an existing --out folder")
    r.add_argument("--end-time", default=None, metavar="T",
                   help="override scene.end_time, e.g. '1 us'")
    r.add_argument("--resolution", type=int, default=None, metavar="N",
                   help="override the resolution: N cells through the thinnest body")
    r.add_argument("--cell-size", default=None, metavar="L",
                   help="override the resolution: cell size, e.g. '2 mm'")
    r.add_argument("--density", default=None, metavar="MODEL",
                   help="override numerics.density: kernel, deformation_gradient or "
                        "affine_corrected")
    r.add_argument("--viscosity-update", default=None, metavar="WHERE",
                   help="override numerics.viscosity_update: rates or kick")
    r.add_argument("--contact-surface", default=None, metavar="WHERE",
                   help="override numerics.contact_surface: particles or cell_faces")
    r.add_argument("--eos", action="append", default=None, metavar="MATERIAL=KIND",
                   help="override a material's EOS: mie_gruneisen, linear or tillotson, e.g. "
                        "'aluminium=tillotson' (repeat for several materials)")
    r.add_argument("--steps", type=int, default=None, metavar="N",
                   help="stop after N steps (a final frame is written)")
    r.add_argument("--restart", action="store_true",
                   help="go on from the checkpoint in --out (written with every frame); "
                        "--end-time may extend the run, nothing else may change")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--petsc", default="", metavar="OPTS",
                   help="PETSc options for the TS, e.g. '-ts_rk_type 4' (prefix hfx_ is added)")
    a = sub.add_parser("analyze", help="measure a run's output: holes, bulge, debris")
    a.add_argument("out_dir", type=Path, help="output folder of 'hybrid-fx run'")
    a.add_argument("--threat-fraction", type=float, default=None, metavar="F",
                   help="fraction of a wall column's elements whose failure threatens the rear "
                        "face (default 0.5)")
    s = sub.add_parser("study", help="run a parametric study or a ballistic-limit search")
    s.add_argument("study", type=Path, help="study file (TOML)")
    s.add_argument("--out", type=Path, default=None,
                   help="study folder (default: the study file's [study].out)")
    s.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="runs at once (default: the study file's [study].jobs, else 1)")
    v = sub.add_parser("verify", help="problems with known answers: error against run time")
    v.add_argument("--quick", action="store_true",
                   help="the small set the test suite runs (default: the full report)")
    v.add_argument("--out", type=Path, default=None,
                   help="report folder (default: docs, or out/verify_quick with --quick)")
    v.add_argument("--resume", action="store_true",
                   help="keep the samples already in OUT/verification_samples.jsonl")
    b = sub.add_parser("bench", help="measure particle-steps per second")
    b.add_argument("--particles", type=int, default=100_000, help="lattice size (default 1e5)")
    b.add_argument("--steps", type=int, default=20, help="timed steps (default 20)")
    b.add_argument("--ranks", default="1,2", help="rank counts to measure (default 1,2)")
    b.add_argument("--threads", default="1,2",
                   help="threads per rank to measure (default 1,2; only combinations that "
                        "fit the cores run)")
    b.add_argument("--repeats", type=int, default=3, metavar="N",
                   help="runs of each lattice combination; the fastest is reported, with the "
                        "spread (default 3)")
    b.add_argument("--shot-cell-size", default="0.5 mm", metavar="L",
                   help="cell size of the Piekutowski shot (default 0.5 mm, ~40k particles)")
    b.add_argument("--shot-end-time", default="8 us", metavar="T",
                   help="simulated time of the shot (default 8 us)")
    b.add_argument("--shot-ranks", type=int, default=2, metavar="N",
                   help="ranks of the shot (default 2, one thread each)")
    b.add_argument("--shot-viscosity-update", default=None, metavar="WHERE",
                   help="numerics.viscosity_update of the shot: rates (default) or kick")
    b.add_argument("--no-shot", action="store_true", help="only the lattice figures")
    b.add_argument("--only-shot", action="store_true", help="only the shot")
    b.add_argument("--model", default="particles,hybrid",
                   help="particles (hydrodynamic), hybrid (with element strength), or both")
    b.add_argument("--json", action="store_true", help="print JSON instead of a table")
    b.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    return p


def _petsc_options(text: str) -> dict[str, str]:
    words = shlex.split(text)
    opts: dict[str, str] = {}
    k = 0
    while k < len(words):
        name = words[k]
        if not name.startswith("-"):
            raise ValueError(f"--petsc: expected an option starting with '-', given {name!r}")
        value = ""
        if k + 1 < len(words) and not words[k + 1].startswith("-"):
            value = words[k + 1]
            k += 1
        opts[name.lstrip("-")] = value
        k += 1
    return opts


def configure_threads(comm) -> int:
    """Set numba's threads per rank; returns them. Collective (a shared-memory split).

    NUMBA_NUM_THREADS, where set, decides. Otherwise the ranks on one node share its cores
    (:func:`hybrid_fx.threads.threads_per_rank`): ``mpirun -n 2`` on two cores gives each
    rank one thread, a single rank gets both.
    """
    import os

    import numba
    from mpi4py import MPI

    from hybrid_fx.threads import threads_per_rank

    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    local_ranks = node.Get_size()
    node.Free()
    if "NUMBA_NUM_THREADS" in os.environ:
        return numba.get_num_threads()
    most = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # set at import
    threads = min(threads_per_rank(local_ranks), most)
    numba.set_num_threads(threads)
    return threads


def _default_out(scene_name: str) -> Path:
    base = Path("out") / scene_name
    path, k = base, 1
    while path.exists() and any(path.iterdir()):
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


def _run(args: argparse.Namespace) -> int:
    from mpi4py import MPI

    from hybrid_fx.checkpoint import CheckpointError
    from hybrid_fx.model import InitialContact, NumericalBlowUp
    from hybrid_fx.output import OutputError, configure_logging
    from hybrid_fx.scene import SceneError, load_scene

    comm = MPI.COMM_WORLD
    configure_logging(comm)
    try:
        # Every rank validates the scene itself: no collective before the input is known good.
        scene = load_scene(args.scene, end_time=args.end_time,
                           cells_through_thinnest=args.resolution, cell_size=args.cell_size,
                           density=args.density, viscosity_update=args.viscosity_update,
                           contact_surface=args.contact_surface, eos=args.eos)
        petsc = _petsc_options(args.petsc)
        if args.steps is not None and args.steps < 1:
            raise ValueError(f"--steps: expected a positive integer, given {args.steps}")
        if args.restart and (args.out is None or args.overwrite):
            raise ValueError("--restart: expected --out FOLDER (the run to go on with) and "
                             "no --overwrite")
    except (SceneError, ValueError) as err:
        if comm.rank == 0:
            print(f"hybrid-fx: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    threads = configure_threads(comm)  # collective: after the input is known good
    out = args.out
    if out is None:
        out = comm.bcast(_default_out(scene.name) if comm.rank == 0 else None, root=0)
    from hybrid_fx.solvers.run import run

    try:
        summary = run(comm, scene, out, overwrite=args.overwrite, restart=args.restart,
                      progress=not args.no_progress, petsc_options=petsc, max_steps=args.steps)
    except (OutputError, InitialContact, CheckpointError) as err:
        if comm.rank == 0:
            print(f"hybrid-fx: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    except NumericalBlowUp:
        return EXIT_DIVERGED
    if comm.rank == 0:
        log.info("output in %s (%d rank(s) x %d thread(s))", out, comm.size, threads)
    return EXIT_INTERRUPTED if summary["status"] == "interrupted" else 0


def _bench(args: argparse.Namespace) -> int:
    from hybrid_fx.solvers import bench

    models = args.model.split(",")
    if any(m not in ("particles", "hybrid") for m in models):
        print(f"hybrid-fx: error: --model: expected particles and/or hybrid, given "
              f"{args.model!r}", file=sys.stderr)
        return EXIT_USER_ERROR
    if args.worker:
        return bench.worker(particles=args.particles, steps=args.steps,
                            strength=models == ["hybrid"])
    if args.repeats < 1:
        print(f"hybrid-fx: error: --repeats: expected an integer >= 1, given {args.repeats}",
              file=sys.stderr)
        return EXIT_USER_ERROR
    from hybrid_fx.scene import VISCOSITY_UPDATES

    if args.shot_viscosity_update not in (None, *VISCOSITY_UPDATES):
        print(f"hybrid-fx: error: --shot-viscosity-update: expected one of "
              f"{list(VISCOSITY_UPDATES)}, given {args.shot_viscosity_update!r}",
              file=sys.stderr)
        return EXIT_USER_ERROR
    try:
        ranks = [int(r) for r in args.ranks.split(",")]
        threads = [int(t) for t in args.threads.split(",")]
    except ValueError:
        print(f"hybrid-fx: error: --ranks/--threads: expected comma-separated integers, given "
              f"{args.ranks!r}/{args.threads!r}", file=sys.stderr)
        return EXIT_USER_ERROR
    results: dict = {"results": []}
    if not args.only_shot:
        results = bench.measure(particles=args.particles, steps=args.steps, ranks=ranks,
                                threads=threads, models=models, repeats=args.repeats)
    if not args.no_shot:
        results["shot"] = bench.shot(cell_size=args.shot_cell_size,
                                     end_time=args.shot_end_time, ranks=args.shot_ranks,
                                     threads=1, viscosity_update=args.shot_viscosity_update)
    print(json.dumps(results, indent=2) if args.json else bench.table(results))
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from hybrid_fx.analysis import AnalysisError, analyze_folder

    try:
        result = analyze_folder(args.out_dir, **(
            {} if args.threat_fraction is None else {"threat_fraction": args.threat_fraction}))
    except AnalysisError as err:
        print(f"hybrid-fx: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    print(json.dumps(result, indent=2, sort_keys=True))
    return 0


def _study(args: argparse.Namespace) -> int:
    from mpi4py import MPI

    from hybrid_fx.output import configure_logging
    from hybrid_fx.solvers.study import StudyError, run_study

    configure_logging(MPI.COMM_WORLD)
    try:
        run_study(args.study, out=args.out, jobs=args.jobs)
    except StudyError as err:
        print(f"hybrid-fx: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    return 0


def _verify(args: argparse.Namespace) -> int:
    import os
    import platform

    from mpi4py import MPI

    from hybrid_fx.output import configure_logging
    from hybrid_fx.verification.report import verify

    comm = MPI.COMM_WORLD
    configure_logging(comm)
    out = args.out or Path("out/verify_quick" if args.quick else "docs")
    machine = (f"{platform.machine()} {os.cpu_count()} cores, {comm.size} rank(s), "
               f"Python {platform.python_version()}")
    command = "hybrid-fx verify" + (" --quick" if args.quick else "")
    verify(comm, out, quick=args.quick, command=command, machine=machine, resume=args.resume)
    if comm.rank == 0:
        log.info("report in %s", out / "verification.md")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hybrid-fx`` command."""
    args = _parser().parse_args(argv)
    return {"run": _run, "analyze": _analyze, "study": _study, "verify": _verify,
            "bench": _bench}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
