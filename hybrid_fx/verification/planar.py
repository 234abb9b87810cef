"""Symmetric planar plate impact: the simulated Hugoniot of aluminium against the EOS's own.

Setup. A thin aluminium flyer (0.3 cm) moves along -z at speed V onto a thicker aluminium
target (0.6 cm; ``target_cm`` sets it, the flyer half of it) at rest, both 2.4 cm x 2.4 cm
wide, with a gap of 1.5 cells between them (beyond eq 5's reach, which the contact of every
pair of particles needs; with the default cells' faces the bodies meet at t = gap / V).
Default numerics, particle terms only (no strength). Because the impact is symmetric, the
contact face moves at V/2 and the target's shocked material has particle velocity up = V/2.

Run time. The run stops when the target's shock should have crossed half the target, from
the linear fit Us = c0 + s up (t = gap/V + target / (2 Us)). The centre column (|x|, |y| < 0.3 cm)
is then still in uniaxial strain: lateral release from the plate edges, at about the sound
speed (~1 cm/us), needs (1.2 - 0.3) cm / (1 cm/us) ~ 0.9 us to reach it. The flyer's
rear release reaches the contact face only after the flyer shock and its release have crossed
the flyer twice (~0.8 us at 2 km/s), so the target shock is still supported.

What is measured, in the centre column of the target.
* Shocked state: target particles with -v_z between 0.4 V and 0.6 V that are at least two cells
  behind the shock front and one cell below the contact face. Medians of kernel density,
  pressure and -v_z.
* Lattice compression lambda: the slope of current z against reference z over the reference
  layers of the shocked state. rho0/lambda is the true (mass-conserving) density; the kernel
  density of a BCC lattice compressed by lambda along a cube axis is predicted (DESIGN notes)
  to read rho0 (3/(2 + lambda^2))^(3/2), i.e. low.
* Shock speed: the front (the deepest place where -v_z reaches V/4, interpolated between
  reference layers) at t_a (quarter of the target) and t_b (half): Us = -dz_front/dt.
* Jump-condition check: rho0 Us_sim up_sim, the momentum-flux pressure, against the EOS pressure
  the particles report.
* Temperatures: the median of the shocked state below the two reference layers at the contact
  face ("temperature"), and the median and the maximum of those two layers themselves
  ("contact_temperature", "contact_temperature_max"), where the first contact's viscous
  heating lands.
Reference: shock_state(EOS, up = V/2) from the Mie-Grueneisen reference table (pressure,
density, shock speed, temperature).

Units cm, g, us, Mbar (1 cm/us = 10 km/s). The demo demos/planar_impact.py prints one run;
``hybrid-fx verify`` runs it at several resolutions and speeds.
"""

from __future__ import annotations

import time

import numpy as np
from mpi4py import MPI

from hybrid_fx.eos import EquationOfState
from hybrid_fx.hugoniot import shock_state
from hybrid_fx.materials import ALUMINIUM
from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import energy_watch, set_up

FLYER, TARGET, WIDTH = 0.3, 0.6, 2.4  # thicknesses and lateral size [cm]
COLUMN = 0.3  # half width of the measured centre column [cm]
#: Gap in cells: beyond the contact kernel's reach (sqrt(3)/2 cell, the corner-centre
#: distance), short enough not to waste steps on free flight.
GAP_CELLS = 1.5


def scene_dict(speed: float, cell_size: float, width: float = WIDTH,
               cfl: float | None = None, density: str | None = None,
               viscosity_linear: float | None = None, contact_surface: str | None = None,
               target: float = TARGET) -> dict:
    """The scene: target (body 0) below z = 0, flyer above the gap, moving along -z.

    ``cfl``, ``density``, ``viscosity_linear`` and ``contact_surface`` replace those
    numerics fields (None: the scene defaults). ``target`` is the target's thickness [cm];
    the flyer is half as thick.
    """
    gap = GAP_CELLS * cell_size
    flyer = target * FLYER / TARGET
    given = {"cfl": cfl, "density": density, "viscosity_linear": viscosity_linear,
             "contact_surface": contact_surface}
    numerics = {k: v for k, v in given.items() if v is not None}
    return {
        "scene": {"name": "planar_impact", "end_time": 1.0},
        "resolution": {"cell_size": cell_size},
        "bodies": [
            {"type": "plate", "name": "target", "material": "aluminium", "thickness": target,
             "size": [width, width], "center": [0, 0, -target / 2]},
            {"type": "plate", "name": "flyer", "material": "aluminium",
             "thickness": flyer, "size": [width, width], "center": [0, 0, gap + flyer / 2],
             "velocity": {"speed": speed, "direction": [0, 0, -1]}},
        ],
        "numerics": numerics,
    }


def _column(sim, comm) -> dict[str, np.ndarray]:
    """Target particles of the centre column, gathered on every rank (evaluates the model)."""
    integ = sim.integrator
    y = integ.state()
    integ.evaluate()
    ps, f = sim.model.particles, sim.model.fields
    x0 = ps.x
    keep = (ps.body == 0) & (np.abs(x0[:, 0]) < COLUMN) & (np.abs(x0[:, 1]) < COLUMN)
    local = {"z0": x0[keep, 2], "z": y[keep, 2], "vz": y[keep, 5] / ps.mass[keep],
             "rho": f.rho[keep], "p": f.pressure[keep], "theta": f.temperature[keep]}
    parts = comm.allgather(local)
    return {k: np.concatenate([p[k] for p in parts]) for k in local}


def _layers(col: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference z, mean current z and mean -v_z of each reference layer, deepest first."""
    z0 = np.round(col["z0"], 9)
    levels, inverse = np.unique(z0, return_inverse=True)
    count = np.bincount(inverse)
    z = np.bincount(inverse, col["z"]) / count
    u = np.bincount(inverse, -col["vz"]) / count
    return levels, z, u


def _front(col: dict[str, np.ndarray], threshold: float) -> float:
    """Current z of the deepest point where the layer-mean -v_z reaches ``threshold``."""
    _, z, u = _layers(col)
    k = int(np.argmax(u >= threshold))  # first layer from the bottom at or above it
    if u[k] < threshold or k == 0:
        raise RuntimeError("no shock front found in the target column")
    w = (threshold - u[k - 1]) / (u[k] - u[k - 1])
    return float(z[k - 1] + w * (z[k] - z[k - 1]))


def measure(*, speed_km_s: float, cell_size_cm: float = 0.05, width_cm: float = WIDTH,
            cfl: float | None = None, density: str | None = None,
            viscosity_linear: float | None = None, contact_surface: str | None = None,
            target_cm: float = TARGET, comm=MPI.COMM_WORLD) -> dict:
    """Run the impact at ``speed_km_s`` and return simulated and Rankine-Hugoniot states.

    Collective on ``comm``; every rank returns the same dict. Velocities in the dict are
    cm/us, pressures Mbar, densities g/cm3, times s (wall) and us (simulated). ``cfl``
    replaces the default Courant number, ``density`` the reference-density model,
    ``viscosity_linear`` the linear viscosity's c_l [-] and ``contact_surface`` where the
    plates meet (None: the scene defaults). ``target_cm`` is the target's thickness (the
    flyer half of it): at 20 km/s the 0.6 cm target leaves only the first, wall-heated
    layers behind the front when the shock is half way.
    """
    wall0 = time.perf_counter()
    v = speed_km_s / 10.0  # cm/us
    doc = scene_dict(v, cell_size_cm, width_cm, cfl, density, viscosity_linear,
                     contact_surface, target_cm)
    sim = set_up(comm, parse_scene(doc))
    n_particles = comm.allreduce(sim.model.size_local, op=MPI.SUM)
    up_est = v / 2
    us_est = ALUMINIUM.bulk_sound_speed + ALUMINIUM.hugoniot_slope * up_est
    t_contact = GAP_CELLS * cell_size_cm / v
    t_a, t_b = t_contact + 0.25 * target_cm / us_est, t_contact + 0.5 * target_cm / us_est

    # The energy alarm of a run: a blow-up at the plate edges must not pass as a measurement.
    watch = energy_watch(sim)
    sim.integrator.run_until(t_a, on_step=watch)
    z_a = _front(_column(sim, comm), v / 4)
    sim.integrator.run_until(t_b, on_step=watch)
    col = _column(sim, comm)
    z_b = _front(col, v / 4)
    shock_speed = (z_a - z_b) / (t_b - t_a)

    # Shocked state: the up ~ V/2 plateau, clear of the front and of the contact face.
    u = -col["vz"]
    shocked = ((u > 0.4 * v) & (u < 0.6 * v) & (col["z"] > z_b + 2 * cell_size_cm)
               & (col["z"] < col["z"].max() - cell_size_cm))
    if np.count_nonzero(shocked) < 10:
        raise RuntimeError(f"only {np.count_nonzero(shocked)} shocked particles in the column")
    levels, z_layer, _ = _layers({k: a[shocked] for k, a in col.items()})
    stretch = float(np.polyfit(levels, z_layer, 1)[0]) if levels.size >= 2 else np.nan
    # The two reference layers at the contact face (a BCC column alternates corner and
    # centre layers, so two layers are half a cell deep).
    z0 = np.round(col["z0"], 9)
    contact = z0 >= np.unique(z0)[-2]
    interior = shocked & ~contact
    rho0 = ALUMINIUM.density
    sim_state = {
        "pressure": float(np.median(col["p"][shocked])),
        "density": float(np.median(col["rho"][shocked])),
        "particle_velocity": float(np.median(u[shocked])),
        "shock_speed": shock_speed,
        "lattice_density": rho0 / stretch,
        "temperature": float(np.median(col["theta"][interior])),
        "contact_temperature": float(np.median(col["theta"][contact])),
        "contact_temperature_max": float(np.max(col["theta"][contact])),
    }
    sim_state["momentum_flux_pressure"] = rho0 * shock_speed * sim_state["particle_velocity"]

    rh = shock_state(EquationOfState(ALUMINIUM.reference_table()), v / 2)
    ref = {"pressure": rh.pressure, "density": rh.density,
           "particle_velocity": rh.particle_velocity, "shock_speed": rh.shock_speed,
           "temperature": rh.temperature}
    rel_error = {k: sim_state[k] / ref[k] - 1.0 for k in ref}
    rel_error["contact_temperature"] = sim_state["contact_temperature"] / rh.temperature - 1.0
    rel_error["jump"] = sim_state["momentum_flux_pressure"] / sim_state["pressure"] - 1.0
    return {
        "speed_km_s": speed_km_s, "cell_size_cm": cell_size_cm, "ranks": comm.size,
        "cfl": sim.integrator.cfl,
        "particles": n_particles, "shocked_particles": int(np.count_nonzero(shocked)),
        "times_us": (t_a, t_b), "steps": sim.integrator.steps,
        "lattice_stretch": stretch,
        "kernel_density_predicted": rho0 * (3.0 / (2.0 + stretch**2)) ** 1.5,
        "simulated": sim_state, "rankine_hugoniot": ref,
        "rel_error": rel_error,
        "wall_s": comm.allreduce(time.perf_counter() - wall0, op=MPI.MAX),
    }
