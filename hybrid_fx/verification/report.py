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
#: The two reference-density models (numerics.density) as variants.
DENSITIES: tuple[Variant, ...] = (("kernel", {"density": "kernel"}),
                                  ("deformation_gradient", {"density": "deformation_gradient"}))


def schemes(*names: str, density: str = "kernel") -> tuple[Variant, ...]:
    """Runge-Kutta schemes (``-ts_rk_type``) as variants, labelled by the scheme's name."""
    return tuple((name, {"scheme": name, "density": density}) for name in names)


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
              (0.1, 0.07), variants=schemes("2a", "4")),
    ]


def full_set() -> list[Study]:
    """The committed report's set: four resolutions per problem."""
    planar = (0.05, 0.045, 0.04, 0.035)  # 0.06 cm leaves no shocked plateau to measure
    elastic = (0.07, 0.06, 0.05, 0.04)
    return [
        *(Study(f"planar_{v:g}kms", f"Planar impact, {v:g} km/s", problems.planar_impact,
                planar, {"speed_km_s": v}, DENSITIES) for v in (2.0, 5.0, 10.0)),
        Study("elastic_uniaxial", "Elastic wave, uniaxial strain", problems.elastic_wave,
              elastic, {"geometry": "uniaxial"}, DENSITIES),
        Study("elastic_bar", "Elastic wave, slender bar", problems.elastic_wave,
              elastic, {"geometry": "bar"}, DENSITIES),
        Study("compression", "Uniform compression and release", problems.uniform_compression,
              (0.1, 0.07, 0.05, 0.035), variants=DENSITIES),
        Study("closed_system", "Closed system, 2 km/s collision, 1 us", problems.closed_system,
              (0.1, 0.08, 0.07, 0.06),
              variants=(*schemes("2a", "3bs", "4"),
                        ("2a, deformation_gradient",
                         {"scheme": "2a", "density": "deformation_gradient"}))),
    ]


def run_studies(comm: MPI.Comm, studies: list[Study], *,
                log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run every study; returns {name: {"title", "samples": [...]}} on every rank."""
    out: dict[str, Any] = {}
    for st in studies:
        samples = []
        for label, options in st.variants:
            for h in st.cell_sizes:
                cpu0 = time.process_time()
                r = st.run(comm, h, **st.options, **options)
                # CPU seconds, summed over ranks: the cost, even on a shared machine.
                r["cpu_s"] = comm.allreduce(time.process_time() - cpu0, op=MPI.SUM)
                r["variant"] = label
                samples.append(r)
                if comm.rank == 0 and log is not None:
                    errs = ", ".join(f"{k} {v:+.3e}" for k, v in r["errors"].items())
                    log(f"{st.name} h = {h:g} cm {label}: {r['particles']} particles, "
                        f"{r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU; {errs}")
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
        ss = res["samples"]
        keys = list(ss[0]["errors"])
        lines += [f"## {res['title']}", "",
                  "| variant | h [cm] | particles | wall [s] | CPU [s] | " + " | ".join(keys)
                  + " |", "|---" * (5 + len(keys)) + "|"]
        for s in ss:
            lines.append(f"| {s['variant']} | {s['cell_size']:g} | {s['particles']:,} | "
                         f"{s['wall_s']:.1f} | {s['cpu_s']:.1f} | "
                         + " | ".join(f"{s['errors'][k]:+.2e}" for k in keys) + " |")
        lines += ["", "| variant | error | order | h for 5% [cm] | CPU [s] | h for 1% [cm] "
                  "| CPU [s] |", "|---|---|---|---|---|---|---|"]
        for variant, per in summary[name].items():
            for key, v in per.items():
                (h5, w5), (h1, w1) = v["needed_0.05"], v["needed_0.01"]
                lines.append(f"| {variant} | {key} | {_fmt(v['order'])} | {_fmt(h5)} | "
                             f"{_fmt(w5)} | {_fmt(h1)} | {_fmt(w1)} |")
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for variant in summary[name]:
            sel = [s for s in ss if str(s["variant"]) == variant]
            for key in keys:
                err = [max(abs(s["errors"][key]), 1e-16) for s in sel]
                for ax, x in zip(axes, ("cpu_s", "particles"), strict=True):
                    ax.loglog([s[x] for s in sel], err, "o-", label=f"{key} ({variant})")
        for ax, label in zip(axes, ("CPU time [s]", "particles"), strict=True):
            ax.set_xlabel(label)
            ax.set_ylabel("|relative error|")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].legend(fontsize=7)
        fig.suptitle(res["title"])
        fig.tight_layout()
        png = folder / "figures" / f"verification_{name}.png"
        fig.savefig(png, dpi=90)
        plt.close(fig)
        lines += ["", f"![{res['title']}](figures/{png.name})", ""]
    md = folder / "verification.md"
    md.write_text("\n".join(lines) + "\n")
    (folder / "verification.json").write_text(json.dumps(
        {"results": results, "summary": summary}, indent=1, default=float) + "\n")
    return md


def verify(comm: MPI.Comm, folder: Path, *, quick: bool, command: str, machine: str
           ) -> dict[str, Any]:
    """Run the quick or full set and write the report into ``folder``; collective."""
    import logging

    results = run_studies(comm, quick_set() if quick else full_set(),
                          log=logging.getLogger("hybrid_fx").info)
    if comm.rank == 0:
        write_report(folder, results, command=command, machine=machine)
    comm.Barrier()
    return results
