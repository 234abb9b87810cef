"""Symmetric planar plate impact: the simulated Hugoniot of aluminium against the EOS's own.

Prints one run of :func:`hybrid_fx.verification.planar.measure` (the set-up and what is
measured are described there). Run: python demos/planar_impact.py --speed 5, or under
mpirun -n 2; only rank 0 prints. Units cm, g, us, Mbar (1 cm/us = 10 km/s).
"""

from __future__ import annotations

import argparse

from mpi4py import MPI

import hybrid_fx  # noqa: F401  (sets up the DOLFINx wheel before dolfinx/petsc4py)
from hybrid_fx.scene import DENSITY_MODELS, Numerics
from hybrid_fx.verification.planar import WIDTH, measure


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=2.0, help="impact speed [km/s]")
    ap.add_argument("--cell-size", type=float, default=0.05, help="hex edge [cm]")
    ap.add_argument("--width", type=float, default=WIDTH,
                    help=f"plate lateral size [cm] (default {WIDTH:g}; hybrid-fx verify uses 1.6)")
    ap.add_argument("--cfl", type=float, default=None,
                    help=f"Courant number (default: the scene default, {Numerics().cfl:g})")
    ap.add_argument("--density", choices=list(DENSITY_MODELS), default=None,
                    help="reference-density model (default: the scene default, affine_corrected)")
    args = ap.parse_args()
    r = measure(speed_km_s=args.speed, cell_size_cm=args.cell_size, width_cm=args.width,
                cfl=args.cfl, density=args.density)
    if MPI.COMM_WORLD.rank != 0:
        return
    s, a, e = r["simulated"], r["rankine_hugoniot"], r["rel_error"]
    print(f"V = {r['speed_km_s']:g} km/s, cell {r['cell_size_cm']:g} cm, {r['particles']} "
          f"particles on {r['ranks']} rank(s), CFL {r['cfl']:g}, {r['steps']} steps, "
          f"{r['wall_s']:.1f} s wall; "
          f"{r['shocked_particles']} shocked particles at t = {r['times_us'][1]:.3f} us")
    print(f"{'':24s}{'simulated':>12s}{'R-H':>12s}{'rel. err':>10s}")
    for key, label in [("particle_velocity", "up [km/s]"), ("shock_speed", "Us [km/s]"),
                       ("pressure", "P [GPa]"), ("density", "rho (particles) [g/cm3]")]:
        scale = {"pressure": 100.0, "density": 1.0}.get(key, 10.0)
        print(f"{label:24s}{s[key] * scale:12.4g}{a[key] * scale:12.4g}{e[key]:+10.2%}")
    print(f"{'rho (lattice) [g/cm3]':24s}{s['lattice_density']:12.4g}{a['density']:12.4g}"
          f"{s['lattice_density'] / a['density'] - 1:+10.2%}")
    print(f"lattice stretch lambda = {r['lattice_stretch']:.4f}: kernel density predicted "
          f"{r['kernel_density_predicted']:.4g}, measured {s['density']:.4g} g/cm3")
    print(f"jump condition: rho0 Us up = {s['momentum_flux_pressure'] * 100:.4g} GPa "
          f"vs particle pressure {s['pressure'] * 100:.4g} GPa")
    theta = a["temperature"] * 1000.0
    print(f"temperature [K]: shocked {s['temperature'] * 1000:.4g} ({e['temperature']:+.1%}), "
          f"the two contact layers median {s['contact_temperature'] * 1000:.4g} "
          f"({s['contact_temperature'] * 1000 / theta:.2f}x) and max "
          f"{s['contact_temperature_max'] * 1000:.4g}, against R-H {theta:.4g}")


if __name__ == "__main__":
    main()
