"""``hybrid-fx verify``: run the problems at several resolutions, write tables and plots.

Collective on ``comm`` (every problem is); rank 0 writes ``verification.md``,
``verification.json`` and the PNG plots. The full set is run by hand and committed to
docs/; ``--quick`` is the small set the test suite runs.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mpi4py import MPI

from hybrid_fx.verification import problems
from hybrid_fx.verification.convergence import needed_for, observed_order

TARGETS = (0.05, 0.01)


Variant = tuple[str, dict[str, Any]]
DEFAULT: tuple[Variant, ...] = (("default", {}),)
#: The report's eq 4 kernel and the default affine-corrected density (numerics.density) as
#: variants; with the max form of the deformation-gradient density for the full report.
DENSITIES: tuple[Variant, ...] = (("kernel", {"density": "kernel"}),
                                  ("affine_corrected", {"density": "affine_corrected"}))
ALL_DENSITIES: tuple[Variant, ...] = (*DENSITIES, ("deformation_gradient",
                                                   {"density": "deformation_gradient"}))


#: The step control the RK schemes ran with before kick-drift-kick became the default: CFL
#: 0.3 on c (1 + c_l) + (1 + c_q) w is about 0.2 on c + 2 w, and 0.3 of 1/sum k/m is
#: viscous safety 0.3 of RK 2a's interval (hybrid_fx.step_bounds).
RK_STEPS = {"cfl": 0.2, "viscous_safety": 0.3}


def schemes(*names: str) -> tuple[Variant, ...]:
    """Time schemes as variants at the default density, labelled by name.

    "kdk" runs with the default step control, RK types (``-ts_rk_type``) with the one they
    ran with before (:data:`RK_STEPS`).
    """
    return tuple((name, {"scheme": name, **({} if name == "kdk" else RK_STEPS)})
                 for name in names)


@dataclass(frozen=True)
class Study:
    """One problem at several cell sizes [cm], in one or more variants.

    A variant is (label, keyword options for the problem), e.g. a Runge-Kutta scheme or a
    reference-density model; every variant runs at every cell size.
    """

    name: str
    title: str
    run: Callable[..., dict[str, Any]]
    cell_sizes: tuple[float, ...]
    options: dict[str, Any] = field(default_factory=dict)
    variants: tuple[Variant, ...] = DEFAULT


def quick_set() -> list[Study]:
    """The test suite's set: one or two coarse resolutions each, two minutes on one core."""
    return [
        Study("planar_5kms", "Planar impact, 5 km/s", problems.planar_impact, (0.05,),
              {"speed_km_s": 5.0}, DENSITIES),
        Study("elastic_uniaxial", "Elastic wave, uniaxial strain", problems.elastic_wave,
              (0.07, 0.05), {"geometry": "uniaxial"}),
        Study("compression", "Uniform compression and release", problems.uniform_compression,
              (0.1, 0.07), variants=DENSITIES),
        Study("closed_system", "Closed system, 2 km/s collision, 1 us", problems.closed_system,
              (0.1, 0.07), variants=schemes("kdk", "2a", "4")),
        Study("shot_temperature", "Sphere-on-plate shot, temperatures 1 us after contact",
              problems.shot_temperature, (0.1,)),
    ]


def full_set() -> list[Study]:
    """The committed report's set: four resolutions per problem."""
    planar = (0.05, 0.045, 0.04, 0.035)  # 0.06 cm leaves no shocked plateau to measure
    elastic = (0.07, 0.06, 0.05, 0.04)
    # The 2 mm bar needs whole cells across it (0.06 cm left the far plane without a front).
    bar = (0.07, 0.05, 0.04, 0.2 / 6)
    return [
        *(Study(f"planar_{v:g}kms", f"Planar impact, {v:g} km/s", problems.planar_impact,
                planar, {"speed_km_s": v}, ALL_DENSITIES) for v in (2.0, 5.0, 10.0)),
        # 20 km/s on a 1.2 cm target, 2 cm wide: on the 0.6 cm target the plateau between
        # the front and the contact is the wall-heated first layers alone; the edges' release
        # reaches the 1.6 cm plates' column at about the measuring time.
        Study("planar_20kms", "Planar impact, 20 km/s (1.2 cm target)", problems.planar_impact,
              planar, {"speed_km_s": 20.0, "target": 1.2, "width": 2.0}),
        Study("elastic_uniaxial", "Elastic wave, uniaxial strain", problems.elastic_wave,
              elastic, {"geometry": "uniaxial"}, ALL_DENSITIES),
        Study("elastic_bar", "Elastic wave, slender bar", problems.elastic_wave,
              bar, {"geometry": "bar"}, ALL_DENSITIES),
        Study("mode_uniaxial", "Fundamental mode, uniaxial strain (long-wave speed)",
              problems.elastic_mode, (0.1, 0.07, 0.05, 0.04), {"geometry": "uniaxial"}),
        Study("mode_bar", "Fundamental mode, slender bar (long-wave speed)",
              problems.elastic_mode, bar, {"geometry": "bar"}),
        Study("compression", "Uniform compression and release", problems.uniform_compression,
              (0.1, 0.07, 0.05, 0.035), variants=ALL_DENSITIES),
        Study("closed_system", "Closed system, 2 km/s collision, 1 us", problems.closed_system,
              (0.1, 0.08, 0.07, 0.06),
              variants=(*schemes("kdk", "2a", "3bs", "4"),
                        ("kdk, kernel", {"scheme": "kdk", "density": "kernel"}))),
        Study("shot_temperature", "Sphere-on-plate shot, temperatures 1 us after contact",
              problems.shot_temperature, (0.1, 0.07, 0.05)),
    ]


def _load_records(comm: MPI.Comm, record: Path | None) -> dict[tuple, dict[str, Any]]:
    """Samples already finished (a JSON line each), by (study, variant, cell size)."""
    done: dict[tuple, dict[str, Any]] = {}
    if comm.rank == 0 and record is not None and record.exists():
        for line in record.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[(r["study"], r["variant"], float(r["cell_size"]))] = r
    return comm.bcast(done, root=0)


def run_studies(comm: MPI.Comm, studies: list[Study], *,
                log: Callable[[str], None] | None = None,
                record: Path | None = None) -> dict[str, Any]:
    """Run every study; returns {name: {"title", "samples": [...]}} on every rank.

    With ``record``, each finished sample is appended to that JSON-lines file (rank 0) and
    samples already in it are not run again: an interrupted report resumes. A sample whose
    measurement fails (RuntimeError, e.g. no wave front found at that resolution) is kept
    as ``{"failed": message}`` and the others go on.
    """
    done = _load_records(comm, record)
    out: dict[str, Any] = {}
    for st in studies:
        samples = []
        for label, options in st.variants:
            for h in st.cell_sizes:
                key = (st.name, label, float(h))
                if key in done:
                    samples.append(done[key])
                    continue
                cpu0 = time.process_time()
                try:
                    r = st.run(comm, h, **st.options, **options)
                except RuntimeError as err:
                    r = {"cell_size": h, "failed": str(err)}
                # CPU seconds, summed over ranks: the cost, even on a shared machine.
                r["cpu_s"] = comm.allreduce(time.process_time() - cpu0, op=MPI.SUM)
                r["variant"] = label
                r["study"] = st.name
                samples.append(r)
                if comm.rank == 0:
                    if record is not None:
                        with record.open("a") as f:
                            f.write(json.dumps(r, default=float) + "\n")
                    if log is not None:
                        errs = (f"failed: {r['failed']}" if "failed" in r else ", ".join(
                            f"{k} {v:+.3e}" for k, v in r["errors"].items()))
                        log(f"{st.name} h = {h:g} cm {label}: "
                            f"{r.get('particles', 0)} particles, {r.get('wall_s', 0):.1f} s "
                            f"wall, {r['cpu_s']:.1f} s CPU; {errs}")
        out[st.name] = {"title": st.title, "samples": samples}
    return out


def _fmt(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"


def summarise(results: dict[str, Any]) -> dict[str, Any]:
    """Per study, variant and error: observed order and (h, CPU s) needed for each target."""
    out: dict[str, Any] = {}
    for name, res in results.items():
        by_variant: dict[str, list[dict]] = {}
        for s in res["samples"]:
            if "failed" not in s:
                by_variant.setdefault(str(s["variant"]), []).append(s)
        out[name] = {}
        for variant, ss in by_variant.items():
            h = [s["cell_size"] for s in ss]
            cpu = [s["cpu_s"] for s in ss]
            out[name][variant] = {
                key: {"order": observed_order(h, [s["errors"][key] for s in ss]),
                      **{f"needed_{t:g}": needed_for(t, h, [s["errors"][key] for s in ss],
                                                     cpu) for t in TARGETS}}
                for key in ss[0]["errors"]}
    return out


def write_report(folder: Path, results: dict[str, Any], *, command: str, machine: str
                 ) -> Path:
    """Write verification.md, verification.json and figures/verification_<name>.png (local)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "figures").mkdir(exist_ok=True)
    summary = summarise(results)
    lines = ["# Verification: error against run time", "",
             f"Made by `{command}` on {machine}, {time.strftime('%Y-%m-%d')}. Errors are "
             "relative and signed. *Wall* is elapsed seconds, *CPU* the process time summed "
             "over ranks: the cost of a run, and on an idle machine with one rank the same "
             "as its wall time; the fits use CPU time, which a busy machine does not "
             "inflate. *Order* is the slope of log|error| against log h; *h for 5% / 1%* and "
             "their CPU times are read off power-law fits of error and CPU time against h "
             "(extrapolated where below every sample; `-` where the error does not fall with "
             "h).", ""]
    for name, res in results.items():
        ss = [s for s in res["samples"] if "failed" not in s]
        failed = [s for s in res["samples"] if "failed" in s]
        keys = list(ss[0]["errors"]) if ss else []
        lines += [f"## {res['title']}", "",
                  "| variant | h [cm] | particles | wall [s] | CPU [s] | " + " | ".join(keys)
                  + " |", "|---" * (5 + len(keys)) + "|"]
        for s in ss:
            lines.append(f"| {s['variant']} | {s['cell_size']:g} | {s['particles']:,} | "
                         f"{s['wall_s']:.1f} | {s['cpu_s']:.1f} | "
                         + " | ".join(f"{s['errors'][k]:+.2e}" for k in keys) + " |")
        for s in failed:
            lines.append(f"| {s['variant']} | {s['cell_size']:g} | - | - | {s['cpu_s']:.1f} | "
                         f"failed: {s['failed']} |" + " |" * max(len(keys) - 1, 0))
        lines += ["", "| variant | error | order | h for 5% [cm] | CPU [s] | h for 1% [cm] "
                  "| CPU [s] |", "|---|---|---|---|---|---|---|"]
        for variant, per in summary[name].items():
            for key, v in per.items():
                (h5, w5), (h1, w1) = v["needed_0.05"], v["needed_0.01"]
                lines.append(f"| {variant} | {key} | {_fmt(v['order'])} | {_fmt(h5)} | "
                             f"{_fmt(w5)} | {_fmt(h1)} | {_fmt(w1)} |")
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        # A colour per error and a line style per variant, each listed once beside the
        # plots: a legend of every (error, variant) pair covered the plots it explained.
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        styles = ("o-", "s--", "^:", "d-.", "v-", "P--", "X:")
        variants = list(summary[name])
        for vi, variant in enumerate(variants):
            sel = [s for s in ss if str(s["variant"]) == variant]
            for ki, key in enumerate(keys):
                err = [max(abs(s["errors"][key]), 1e-16) for s in sel]
                for ax, x in zip(axes, ("cpu_s", "particles"), strict=True):
                    ax.loglog([s[x] for s in sel], err, styles[vi % len(styles)],
                              color=colours[ki % len(colours)], markersize=4)
        for ax, label in zip(axes, ("CPU time [s]", "particles"), strict=True):
            ax.set_xlabel(label)
            ax.set_ylabel("|relative error|")
            ax.grid(True, which="both", alpha=0.3)
        handles = [Line2D([], [], color=colours[ki % len(colours)], lw=2, label=key)
                   for ki, key in enumerate(keys)]
        if len(variants) > 1:
            # (an empty line of the same format string is the variant's legend entry)
            handles += [axes[0].plot([], [], styles[vi % len(styles)], color="k",
                                     label=str(variant))[0]
                        for vi, variant in enumerate(variants)]
        fig.legend(handles=handles, loc="center right", fontsize=8, frameon=False)
        fig.suptitle(res["title"])
        fig.tight_layout(rect=(0, 0, 0.84, 1))
        png = folder / "figures" / f"verification_{name}.png"
        fig.savefig(png, dpi=90)
        plt.close(fig)
        lines += ["", f"![{res['title']}](figures/{png.name})", ""]
    md = folder / "verification.md"
    md.write_text("\n".join(lines) + "\n")
    (folder / "verification.json").write_text(json.dumps(
        {"results": results, "summary": summary}, indent=1, default=float) + "\n")
    return md


def verify(comm: MPI.Comm, folder: Path, *, quick: bool, command: str, machine: str,
           resume: bool = False) -> dict[str, Any]:
    """Run the quick or full set and write the report into ``folder``; collective.

    Finished samples go to ``folder/verification_samples.jsonl``; with ``resume`` the
    samples already there are kept and not run again, otherwise the file starts afresh.
    """
    import logging

    if comm.rank == 0:
        folder.mkdir(parents=True, exist_ok=True)
        if not resume:
            (folder / "verification_samples.jsonl").unlink(missing_ok=True)
    comm.Barrier()
    results = run_studies(comm, quick_set() if quick else full_set(),
                          log=logging.getLogger("hybrid_fx").info,
                          record=folder / "verification_samples.jsonl")
    if comm.rank == 0:
        write_report(folder, results, command=command, machine=machine)
    comm.Barrier()
    return results
