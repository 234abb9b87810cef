"""What power-of-two step bins per particle would save on Piekutowski's shot (one rank).

Runs the shot (or any scene file, ``--scene``) with today's global step and, every few
steps, assigns each particle the bin its own stable step allows (:mod:`hybrid_fx.step_bins`,
the neighbour limiter included). It prints, per finest step on average:

* ``updates``: the particle updates bins would do over those of the global step (the
  particles' force sums and kicks);
* ``densities``: the particles that would need a density and an EOS call (the updated ones
  and their listed neighbours), over all particles;
* ``wave only``: the global step the wave bound alone would allow (CFL times the smallest
  wave bound), over the step taken: what a viscosity that did not bound the step (an
  implicit one) could gain at most.

Their inverses bound what bins can gain on this shot: the work per step that scales with
the particles (pair forces, density, elements) shrinks at most by those factors, and the
step count stays the global one's. Run from the repository root:

    .venv/bin/python benchmarks/step_bins_potential.py --end-time 8 --json out.json
    .venv/bin/python benchmarks/step_bins_potential.py --scene demos/iscl_case1.toml --end-time 15

Units: cell size in mm, times in us.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np


def densities_needed(pi: np.ndarray, pj: np.ndarray, bins: np.ndarray) -> float:
    """Mean over one cycle of finest steps of the fraction of particles needing a density."""
    cycle = 1 << int(bins.max(initial=0))
    total = 0.0
    for phase in range(cycle):
        active = phase % np.left_shift(1, bins) == 0
        need = active.copy()
        need[pi[active[pj]]] = True
        need[pj[active[pi]]] = True
        total += need.mean()
    return total / cycle


def main() -> None:
    """Run the shot and print the bins' update and density fractions."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, help="a scene file instead of the shot")
    ap.add_argument("--cell-size", type=float, default=0.5, help="the shot's cell size [mm]")
    ap.add_argument("--end-time", type=float, default=8.0, help="end time [us]")
    ap.add_argument("--max-level", type=int, default=6, help="largest bin [-]")
    ap.add_argument("--every", type=int, default=10, help="sample every this many steps")
    ap.add_argument("--viscosity-update", choices=("rates", "kick"),
                    help="replaces the scene's numerics.viscosity_update")
    ap.add_argument("--json", type=Path, help="write the samples here")
    args = ap.parse_args()

    from mpi4py import MPI

    import hybrid_fx  # noqa: F401  (sets up the DOLFINx wheel)
    from hybrid_fx.scene import load_scene
    from hybrid_fx.solvers.bench import shot_scene_file
    from hybrid_fx.solvers.run import set_up
    from hybrid_fx.step_bins import assign_bins, limit_bins, update_fraction

    if MPI.COMM_WORLD.size != 1:
        raise SystemExit("step_bins_potential.py runs on one rank (the limiter here is local)")
    folder = Path(tempfile.mkdtemp(prefix="hfx_bins_"))
    scene = load_scene(args.scene or shot_scene_file(folder, cell_size=f"{args.cell_size} mm",
                                                     end_time=f"{args.end_time} us"),
                       viscosity_update=args.viscosity_update)
    sim = set_up(MPI.COMM_WORLD, scene)
    model, integ = sim.model, sim.integrator
    samples = []

    def sample(dt: float) -> None:
        if integ.steps % args.every:
            return
        own = integ.policy.particle_steps(model.step_bounds.wave, model.step_bounds.rate)
        free = assign_bins(own, min(dt, float(own.min())), max_level=args.max_level)
        bins = limit_bins(model.pi, model.pj, free)
        wave_only = integ.policy.cfl * float(model.step_bounds.wave.min(initial=np.inf))
        samples.append({"t_us": integ.time, "dt_us": dt, "unlimited": update_fraction(free),
                        "wave_only": wave_only / dt,
                        "updates": update_fraction(bins),
                        "densities": densities_needed(model.pi, model.pj, bins),
                        "bins": np.bincount(bins, minlength=args.max_level + 1).tolist()})

    integ.run_until(args.end_time, on_step=sample)
    updates = float(np.mean([s["updates"] for s in samples]))
    need = float(np.mean([s["densities"] for s in samples]))
    # Steps scale as 1/dt: the mean of dt/dt_wave is the step count's ratio.
    wave_steps = float(np.mean([1.0 / s["wave_only"] for s in samples]))
    print(f"{model.size_local} particles, {integ.steps} steps to {integ.time:.3f} us, "
          f"{len(samples)} samples")
    print(f"updates with bins / global: {updates:.3f} (at most {1 / updates:.2f}x fewer)")
    print(f"particles needing a density: {need:.3f} (at most {1 / need:.2f}x fewer)")
    print(f"steps with the wave bound alone / steps taken: {wave_steps:.3f}")
    for s in samples[:: max(1, len(samples) // 12)]:
        print(f"  t = {s['t_us']:.3f} us  dt = {s['dt_us']:.2e} us  updates {s['updates']:.3f}"
              f"  densities {s['densities']:.3f}  wave only {s['wave_only']:.2f}"
              f"  bins {s['bins']}")
    if args.json:
        args.json.write_text(json.dumps({"particles": model.size_local, "steps": integ.steps,
                                         "updates": updates, "densities": need,
                                         "wave_only_steps": wave_steps,
                                         "samples": samples}, indent=1))


if __name__ == "__main__":
    main()
