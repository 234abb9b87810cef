"""The planar impact's Rankine-Hugoniot errors against the linear viscosity c_l.

The sweep behind the default c_l (docs/verification.md, "the linear viscosity halved"; and
docs/method.md, "The linear viscosity at 0.05"): symmetric aluminium impacts at 0.5 mm
cells, 1.6 cm wide as ``hybrid-fx verify``, every other numerics field default. The c_l
swept is ``numerics.viscosity_linear``, the bodies' own pairs'; eq 5's pairs, where the
plates meet, keep ``viscosity_linear_contact`` (0.25 by default). Outside ``make test``
(about a minute a run on 2 cores), e.g.

    .venv/bin/mpirun -n 2 .venv/bin/python benchmarks/viscosity_sweep.py --speeds 2 5 10

One line per run on rank 0: steps, relative errors of up, Us, P, rho and the interior
temperature, the contact layers' temperature over R-H, and the jump condition
rho0 Us up / P - 1 of the simulated state.
"""

from __future__ import annotations

import argparse

from mpi4py import MPI

from hybrid_fx.verification.planar import measure


def main() -> None:
    """Parse the arguments and run the sweep; collective."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--viscosity-linear", type=float, nargs="+", default=[0.25, 0.05],
                    help="c_l values of the bodies' own pairs [-]")
    ap.add_argument("--speeds", type=float, nargs="+", default=[2.0, 5.0, 10.0],
                    help="impact speeds [km/s]")
    ap.add_argument("--cell-size", type=float, default=0.05, help="cell size [cm]")
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    for c_l in args.viscosity_linear:
        for speed in args.speeds:
            r = measure(speed_km_s=speed, cell_size_cm=args.cell_size, viscosity_linear=c_l)
            e, s = r["rel_error"], r["simulated"]
            jump = s["momentum_flux_pressure"] / s["pressure"] - 1.0
            if comm.rank == 0:
                print(f"c_l={c_l:g} V={speed:g} km/s steps={r['steps']} "
                      f"up={e['particle_velocity']:+.4f} Us={e['shock_speed']:+.4f} "
                      f"P={e['pressure']:+.4f} rho={e['density']:+.4f} "
                      f"T={e['temperature']:+.3f} contact={e['contact_temperature'] + 1:.2f}x "
                      f"jump={jump:+.4f} wall={r['wall_s']:.0f} s", flush=True)


if __name__ == "__main__":
    main()
