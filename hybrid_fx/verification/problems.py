"""Problems with known answers, each a function of the resolution (cell size h [cm]).

Every problem is collective on ``comm`` and returns, on every rank, a dict with
``cell_size`` [cm], ``particles``, ``wall_s`` [s] and ``errors`` (relative, signed). Each
takes ``density`` (one of ``hybrid_fx.scene.DENSITY_MODELS``; None: the scene default). The
geometry makes the 1-D answer valid without symmetry conditions: plates many cells wide, and
measurements in a central column before the lateral release reaches it (said per problem).

- :func:`planar_impact`: symmetric Al-on-Al plate impact against Rankine-Hugoniot
  (:mod:`hybrid_fx.verification.planar`).
- :func:`elastic_wave`: a 20 m/s velocity step inside one body; front speed against
  sqrt((K + 4/3 G)/rho) (uniaxial strain, a wide plate) or sqrt(E/rho) (a slender bar), and
  the stress jump rho0 c V/2 against rho0 c_measured u_measured.
- :func:`uniform_compression`: a block compressed uniformly by 10% in length and released:
  kernel density, pressure and temperature against the EOS on the initial isentrope.
- :func:`closed_system`: two blocks colliding at 500 m/s inside a closed system, long run:
  drift of total energy and momentum.
- :func:`spall`: a symmetric impact inside one plate; the peak element tension at the spall
  plane against the impact pressure rho0 Us up, and whether elements failed.
- :func:`shot_temperature`: Piekutowski's sphere-on-plate shot 1 us after contact; the
  shocked particles' temperature percentiles against the Rankine-Hugoniot temperature of
  the symmetric impact (issue 12's contact heating target: the 99th within 2x).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from mpi4py import MPI

from hybrid_fx.elements.damage import FAILURE_CAUSES
from hybrid_fx.materials import ALUMINIUM
from hybrid_fx.scene import parse_scene

WAVE_SPEED = 0.002  # 20 m/s [cm/us]: elastic, the uniaxial yield point is ~120 m/s
#: [numerics] with no linear viscosity on any pair (the bodies' own and eq 5's).
NO_LINEAR_VISCOSITY = {"viscosity_linear": 0.0, "viscosity_linear_contact": 0.0}


def _result(cell: float, particles: int, wall: float, errors: dict[str, float],
            **extra: Any) -> dict[str, Any]:
    return {"cell_size": cell, "particles": particles, "wall_s": wall, "errors": errors,
            **extra}


def _sim(comm: MPI.Comm, doc: dict, **numerics: Any):
    """The scene's simulation with these numerics fields (None: the scene's own)."""
    from hybrid_fx.solvers.run import set_up

    num = doc.setdefault("numerics", {})
    num.update({k: v for k, v in numerics.items() if v is not None})
    return set_up(comm, parse_scene(doc))


def _watch(sim, start_total: float | None = None):
    """The run's energy alarm for a problem's own stepping (``solvers.run.energy_watch``)."""
    from hybrid_fx.solvers.run import energy_watch

    return energy_watch(sim, start_total)


def planar_impact(comm: MPI.Comm, cell_size: float, *, speed_km_s: float,
                  width: float = 1.6, target: float = 0.6, cfl: float | None = None,
                  density: str | None = None, contact_surface: str | None = None
                  ) -> dict[str, Any]:
    """Shock and particle speed, pressure, density (particle and lattice), temperature errors.

    "temperature" is the shocked state's below the two contact layers, "contact_temperature"
    the median of those two layers, each against the Rankine-Hugoniot temperature; "jump"
    is the jump condition rho0 Us up against the particles' pressure. ``width`` and
    ``target`` are the plates' width and the target's thickness [cm].
    """
    from hybrid_fx.verification.planar import measure

    r = measure(speed_km_s=speed_km_s, cell_size_cm=cell_size, width_cm=width, cfl=cfl,
                density=density, contact_surface=contact_surface, target_cm=target, comm=comm)
    s, ref = r["simulated"], r["rankine_hugoniot"]
    errors = {"shock_speed": r["rel_error"]["shock_speed"],
              "particle_velocity": r["rel_error"]["particle_velocity"],
              "pressure": r["rel_error"]["pressure"],
              "density": r["rel_error"]["density"],
              "lattice_density": s["lattice_density"] / ref["density"] - 1.0,
              "temperature": r["rel_error"]["temperature"],
              "contact_temperature": r["rel_error"]["contact_temperature"],
              "jump": r["rel_error"]["jump"]}
    return _result(cell_size, r["particles"], r["wall_s"], errors, steps=r["steps"])


def wave_speed(geometry: str) -> float:
    """Aluminium's analytic elastic wave speed [cm/us] in ``geometry``.

    sqrt((K + 4/3 G) / rho) under "uniaxial" strain, sqrt(E / rho) along a slender "bar".

    Raises:
        ValueError: Another geometry (before any mesh or collective call).
    """
    k, g, rho = ALUMINIUM.bulk_modulus, ALUMINIUM.shear_modulus, ALUMINIUM.density
    if geometry == "uniaxial":
        return float(np.sqrt((k + 4 / 3 * g) / rho))
    if geometry == "bar":
        return float(np.sqrt(9 * k * g / (3 * k + g) / rho))
    raise ValueError(f"geometry: expected 'uniaxial' or 'bar', given {geometry!r}")


def _elastic_body(comm: MPI.Comm, cell_size: float, *, length: float, size: float,
                  **numerics: Any):
    """An elastic wave's aluminium plate, set up: ``size`` wide, ``length`` along z [cm].

    Centred at 0, linear viscosity off (at 20 m/s a pulse is elastic).
    """
    doc = {"scene": {"end_time": 1.0}, "resolution": {"cell_size": cell_size},
           "numerics": dict(NO_LINEAR_VISCOSITY),
           "bodies": [{"type": "plate", "material": "aluminium", "thickness": length,
                       "size": [size, size], "center": [0, 0, 0]}]}
    return _sim(comm, doc, **numerics)


def elastic_wave(comm: MPI.Comm, cell_size: float, *, geometry: str,
                 scheme: str | None = None, cfl: float | None = None,
                 viscous_safety: float | None = None, density: str | None = None
                 ) -> dict[str, Any]:
    """Front speed and stress jump of an elastic wave; ``geometry`` "uniaxial" or "bar".

    Uniaxial: a 1.6 cm wide, 1.2 cm thick plate, planes 1.5 and 4.5 mm below the step, a
    central column |x|, |y| < 1.5 mm (the lateral release arrives after the front has passed
    both planes). Bar: a 2 mm square bar 5 cm long, planes 8 and 23 mm from the step (4+
    widths, for the bar wave to form). Linear viscosity off: at 20 m/s the pulse is elastic.
    """
    expected = wave_speed(geometry)
    if geometry == "uniaxial":
        thickness, size, planes, column, tail = 1.2, 1.6, (-0.15, -0.45), 0.15, 0.15
    else:
        # The bar's front is spread (dispersion): run until just before the far end's
        # reflection reaches the second plane (2.7 cm of travel; 2.55 here), so that it passes the
        # arrival levels there.
        thickness, size, planes, column, tail = 5.0, 0.2, (-0.8, -2.3), 1.0, 0.25
    wall0 = time.perf_counter()
    sim = _elastic_body(comm, cell_size, length=thickness, size=size, scheme=scheme, cfl=cfl,
                        viscous_safety=viscous_safety, density=density)
    rho = ALUMINIUM.density
    integ, ps = sim.integrator, sim.model.particles
    y = integ.state()
    upper = ps.x[:, 2] > 0.0
    y[upper, 5] = -WAVE_SPEED * ps.mass[upper]
    integ.x.getArray()[:] = y.ravel()
    near = [(np.abs(ps.x[:, 2] - p) < 0.3 * cell_size) & (np.abs(ps.x[:, 0]) < column)
            & (np.abs(ps.x[:, 1]) < column) for p in planes]
    times: list[float] = []
    means: list[list[float]] = [[], []]
    watch = _watch(sim)
    while integ.time < (abs(planes[1]) + tail) / expected:
        watch(integ.step())
        v = -integ.state()[:, 5] / ps.mass
        times.append(integ.time)
        for j, sel in enumerate(near):
            means[j].append(comm.allreduce(float(v[sel].sum()))
                            / comm.allreduce(int(sel.sum())))
    arrivals = [front_arrival(np.array(times), np.array(m), WAVE_SPEED / 2) for m in means]
    speed = (planes[0] - planes[1]) / (arrivals[1] - arrivals[0])
    t = np.array(times)
    # Particle velocity behind the front (V/2): the first plane's mean once the front has
    # passed it by four cells, to the end (without linear viscosity the plateau rings).
    after = t > arrivals[0] + 4 * cell_size / expected
    up = float(np.mean(np.array(means[0])[after])) if after.any() else float(means[0][-1])
    jump = rho * speed * up  # momentum-flux stress jump [Mbar]
    n = comm.allreduce(sim.model.size_local)
    wall = comm.allreduce(time.perf_counter() - wall0, op=MPI.MAX)
    return _result(cell_size, n, wall,
                   {"speed": speed / expected - 1.0,
                    "stress_jump": jump / (rho * expected * WAVE_SPEED / 2) - 1.0},
                   steps=integ.steps, expected_speed=expected)


def elastic_mode(comm: MPI.Comm, cell_size: float, *, geometry: str,
                 scheme: str | None = None, cfl: float | None = None,
                 density: str | None = None) -> dict[str, Any]:
    """The long-wave speed from a body's fundamental mode; ``geometry`` "uniaxial" or "bar".

    The body starts undeformed with v_z = V cos(pi z' / L) (z' from its lower face, L its
    length along z), the free-free fundamental; the upper half's momentum less the lower
    half's, over a central column, follows cos(omega t) with omega = pi c / L, and its first
    zero crossing, at a quarter period L / (2 c), gives c. A front launched by a velocity
    step (:func:`elastic_wave`) carries every wavelength down to the cell and spreads as it
    runs (dispersion); a mode carries one, 2L long, and reads the speed at that wavelength:
    the long-wave speed where L spans many cells.

    Uniaxial: the plate of :func:`elastic_wave`, 1.2 cm thick (24 cells at 0.5 mm), 2.4 cm
    wide so that the release from its sides reaches the column |x|, |y| < 1.5 mm after the
    quarter period. Bar: the 2 mm square bar, 5 cm long. Linear viscosity off.
    """
    expected = wave_speed(geometry)
    length, size, column = (1.2, 2.4, 0.15) if geometry == "uniaxial" else (5.0, 0.2, 1.0)
    wall0 = time.perf_counter()
    sim = _elastic_body(comm, cell_size, length=length, size=size, scheme=scheme, cfl=cfl,
                        density=density)
    integ, ps = sim.integrator, sim.model.particles
    y = integ.state()
    y[:, 5] = WAVE_SPEED * np.cos(np.pi * (ps.x[:, 2] + length / 2) / length) * ps.mass
    integ.x.getArray()[:] = y.ravel()
    inside = (np.abs(ps.x[:, 0]) < column) & (np.abs(ps.x[:, 1]) < column)
    sign = np.where(ps.x[:, 2] < 0.0, 1.0, -1.0) * inside

    def amplitude() -> float:
        # Read in place: the momenta p_z are column 5 of the solution's (n, 7) rows.
        pz = integ.x.getArray(readonly=True).reshape(-1, y.shape[1])[:, 5]
        return comm.allreduce(float(np.dot(sign, pz)))

    watch = _watch(sim)
    t, a = [0.0], [amplitude()]
    while a[-1] > 0.0:
        if integ.time > length / expected:  # half a period: the mode never crossed zero
            raise RuntimeError("the mode did not reverse within half its period")
        watch(integ.step())
        t.append(integ.time)
        a.append(amplitude())
    quarter = t[-2] + a[-2] * (t[-1] - t[-2]) / (a[-2] - a[-1])
    speed = length / (2.0 * quarter)
    n = comm.allreduce(sim.model.size_local)
    wall = comm.allreduce(time.perf_counter() - wall0, op=MPI.MAX)
    return _result(cell_size, n, wall, {"speed": speed / expected - 1.0},
                   steps=integ.steps, expected_speed=expected)


#: Fractions of the plateau whose first crossings a front's arrival averages, centred on
#: the half (the level a single reading would take). The front rises in a staircase (the
#: lattice's layers take the load in turn), so one level's crossing jumps by up to a step
#: as the step changes: the uniaxial wave at 0.5 mm read -2.6% to +1.0% with the half
#: level alone over CFL 0.27-0.44 (old and new schemes), -1.4% to -2.7% with these five
#: (-1.5% to -2.1% over CFL 0.36-0.44 with today's default; docs/verification.md). The
#: spread front makes the reading depend on the levels (0.2-0.6 read -0.3%), hence levels
#: symmetric about the half.
ARRIVAL_LEVELS = tuple(np.linspace(0.3, 0.7, 5))


def front_arrival(t: np.ndarray, v: np.ndarray, plateau: float) -> float:
    """The time a rising front reaches a plane: the mean first crossing of ARRIVAL_LEVELS.

    Args:
        t: Sample times [us], increasing.
        v: The plane's mean particle velocity at those times [cm/us], starting below
            every level.
        plateau: The velocity behind the front [cm/us].

    Returns:
        The mean over the levels of the time, interpolated linearly between samples, at
        which ``v`` first exceeds ``level * plateau`` [us].

    Raises:
        RuntimeError: ``v`` never reaches a level, or starts above it.
    """
    times = []
    for level in ARRIVAL_LEVELS:
        target = level * plateau
        j = int(np.argmax(v > target))
        if j == 0:
            raise RuntimeError("the wave never reached a measuring plane")
        times.append(t[j - 1] + (target - v[j - 1]) * (t[j] - t[j - 1]) / (v[j] - v[j - 1]))
    return float(np.mean(times))


def uniform_compression(comm: MPI.Comm, cell_size: float, *, stretch: float = 0.9,
                        density: str | None = None) -> dict[str, Any]:
    """A 6 x 6 x 6 mm aluminium block scaled by ``stretch`` in every direction, then back.

    Positions are imposed (no time stepping), so the entropy is the initial one: density
    must read rho0 / stretch^3 and pressure and temperature the EOS at that density on the
    initial isentrope, for every particle; released, rho0 and zero pressure again.
    """
    from hybrid_fx.eos import EquationOfState

    wall0 = time.perf_counter()
    doc = {"scene": {"end_time": 1.0}, "resolution": {"cell_size": cell_size},
           "numerics": {**NO_LINEAR_VISCOSITY, "viscosity_quadratic": 0.0},
           "bodies": [{"type": "plate", "material": "aluminium", "thickness": 0.6,
                       "size": [0.6, 0.6], "center": [0, 0, 0]}]}
    sim = _sim(comm, doc, density=density)
    model, integ = sim.model, sim.integrator
    y0 = integ.state()
    # Specific entropy of the initial state (uniform): s = c_v ln X [Mbar cm3/(g kK)].
    s0 = comm.allreduce(float(np.max(model.cv * np.log(y0[:, 6]), initial=-np.inf)),
                        op=MPI.MAX)
    eos = EquationOfState(ALUMINIUM.reference_table())
    rho_c = ALUMINIUM.density / stretch**3
    _, p_c, t_c, _ = eos.evaluate(np.array([rho_c]), np.array([s0]))
    errors: dict[str, float] = {}
    for label, scale, rho_ref, p_ref in (("compressed", stretch, rho_c, float(p_c[0])),
                                         ("released", 1.0, ALUMINIUM.density, 0.0)):
        y = y0.copy()
        y[:, :3] *= scale
        model.rates(0.0, y)
        f = model.fields
        d_rho = comm.allreduce(float(np.max(np.abs(f.rho / rho_ref - 1.0), initial=0.0)),
                               op=MPI.MAX)
        scale_p = float(p_c[0])  # released: the pressure error relative to the compressed
        d_p = comm.allreduce(float(np.max(np.abs(f.pressure - p_ref), initial=0.0)),
                             op=MPI.MAX) / scale_p
        errors[f"{label}_density"] = d_rho
        errors[f"{label}_pressure"] = d_p
        if label == "compressed":
            d_t = comm.allreduce(float(np.max(np.abs(f.temperature / t_c[0] - 1),
                                              initial=0.0)), op=MPI.MAX)
            errors["compressed_temperature"] = d_t
    n = comm.allreduce(model.size_local)
    wall = comm.allreduce(time.perf_counter() - wall0, op=MPI.MAX)
    return _result(cell_size, n, wall, errors)


def closed_system(comm: MPI.Comm, cell_size: float, *, duration: float = 1.0,
                  scheme: str | None = None, cfl: float | None = None,
                  viscous_safety: float | None = None, density: str | None = None
                  ) -> dict[str, Any]:
    """Two 4 mm aluminium blocks, one moving onto the other at 2 km/s, for ``duration`` [us].

    A closed system: total energy (kinetic + stored, dissipation in entropy) and momentum
    must keep their initial values. The run lasts ``duration`` after contact (1 us is about
    16 crossings of a block by the elastic wave; the blocks yield, bounce and ring). Errors:
    energy relative to the initial total, momentum relative to the sum of |m v|. Full hybrid
    model (strength on).
    """
    wall0 = time.perf_counter()
    gap = 1.5 * cell_size  # beyond the contact kernel's reach
    doc = {"scene": {"end_time": 1.0}, "resolution": {"cell_size": cell_size},
           "bodies": [
               {"type": "plate", "name": "target", "material": "aluminium", "thickness": 0.4,
                "size": [0.6, 0.6], "center": [0, 0, 0]},
               {"type": "plate", "name": "flyer", "material": "aluminium", "thickness": 0.4,
                "size": [0.6, 0.6], "center": [0, 0, 0.4 + gap],
                "velocity": {"speed": "2 km/s", "direction": [0, 0, -1]}}]}
    sim = _sim(comm, doc, scheme=scheme, cfl=cfl, viscous_safety=viscous_safety,
               density=density)
    model, integ = sim.model, sim.integrator
    y = integ.state()
    integ.evaluate()
    e0 = sum(model.energies(y))
    p0 = model.momentum(y)
    scale = comm.allreduce(float(np.linalg.norm(y[:, 3:6], axis=1).sum()))
    integ.run_until(gap / 0.2 + duration, on_step=_watch(sim, e0))
    y = integ.state()
    integ.evaluate()
    e1 = sum(model.energies(y))
    p1 = model.momentum(y)
    n = comm.allreduce(model.size_local)
    wall = comm.allreduce(time.perf_counter() - wall0, op=MPI.MAX)
    return _result(cell_size, n, wall,
                   {"energy": (e1 - e0) / e0,
                    "momentum": float(np.linalg.norm(p1 - p0)) / scale},
                   steps=integ.steps, sim_time_us=integ.time, scheme=integ.scheme,
                   cfl=integ.cfl)


def spall(comm: MPI.Comm, cell_size: float, *, speed_m_s: float, width: float = 1.6,
          end_time: float = 1.3, free_flyer: bool = False,
          contact_surface: str | None = None) -> dict[str, Any]:
    """Peak tension where the release waves of a symmetric impact meet; failed elements.

    A 0.2 cm aluminium flyer moving down at ``speed_m_s`` onto a 0.4 cm target. By default
    both are one plate 0.6 cm thick whose upper third moves: a symmetric impact with no gap,
    so no contact between flyer and target. With ``free_flyer`` the flyer is a body of its
    own, 0.9 cells above the target (its corners just beyond eq 5's reach of 0.87 cells),
    meeting it through the contact that ``contact_surface`` names (None: the scene
    default); ``end_time`` then counts from the time the cells' faces meet. The releases
    from the two free faces meet 0.2 cm above the lower face near 1 us and put it in tension
    rho0 Us up (up = V/2, 1-D, elastic release); by ``end_time`` [us] the lateral release
    has not reached the central column (|x|, |y| < 1.5 mm) of a plate ``width`` [cm] wide.
    Returns the peak tensile pressure [Mbar] of the column's elements still carried, the
    analytic value, and the number of failed elements, also by cause (aluminium's spall
    stress is 0.012 Mbar).
    """
    wall0 = time.perf_counter()
    speed = speed_m_s * 1e-4  # cm/us
    if free_flyer:
        gap = 0.9 * cell_size
        end_time += gap / speed
        bodies = [{"type": "plate", "name": "target", "material": "aluminium",
                   "thickness": 0.4, "size": [width, width], "center": [0, 0, -0.1]},
                  {"type": "plate", "name": "flyer", "material": "aluminium",
                   "thickness": 0.2, "size": [width, width], "center": [0, 0, 0.2 + gap],
                   "velocity": {"speed": f"{speed_m_s} m/s", "direction": [0, 0, -1]}}]
    else:
        bodies = [{"type": "plate", "material": "aluminium", "thickness": 0.6,
                   "size": [width, width], "center": [0, 0, 0]}]
    doc = {"scene": {"end_time": end_time}, "resolution": {"cell_size": cell_size},
           "bodies": bodies}
    sim = _sim(comm, doc, contact_surface=contact_surface)
    integ, ps, terms = sim.integrator, sim.model.particles, sim.model.elements
    if not free_flyer:
        y = integ.state()
        flyer = ps.x[:, 2] > 0.1
        y[flyer, 5] = -speed * ps.mass[flyer]
        integ.x.getArray()[:] = y.ravel()
    integ.run_until(end_time, on_step=_watch(sim))
    # Each element's historical peak tensile pressure (the state eq 24 reads), so the
    # measurement costs no evaluation of its own; of the intact elements only.
    centre = ps.x[terms.conn[:, 8]]
    column = ((np.abs(centre[:, 0]) < 0.15) & (np.abs(centre[:, 1]) < 0.15)
              & terms.state.active)
    peak = float(terms.state.p_max[column].max(initial=0.0))
    up = 0.5 * speed_m_s * 1e-4
    al = ALUMINIUM
    analytic = al.density * (al.bulk_sound_speed + al.hugoniot_slope * up) * up
    peak = comm.allreduce(peak, op=MPI.MAX)
    n = comm.allreduce(sim.model.size_local)
    wall = comm.allreduce(time.perf_counter() - wall0, op=MPI.MAX)
    totals = terms.totals()
    causes = np.sum(totals["failed_by_cause"], axis=0)
    return _result(cell_size, n, wall, {"tension": peak / analytic - 1.0},
                   tension=peak, analytic=analytic, steps=integ.steps,
                   failed_elements=totals["failed_elements"],
                   failed_by_cause=dict(zip(FAILURE_CAUSES, causes.tolist(), strict=True)))


#: A particle counts as shocked in :func:`shot_temperature` above this temperature [kK]
#: (100 K over the 300 K it starts at; the elastic precursor heats by a few K).
SHOCKED_TEMPERATURE = 0.4


def shot_temperature(comm: MPI.Comm, cell_size: float, *, after_contact: float = 1.0,
                     density: str | None = None) -> dict[str, Any]:
    """Temperature percentiles of the shocked particles of the sphere-on-plate shot.

    The bench's shot (:func:`hybrid_fx.solvers.bench.shot_scene`: a 9.53 mm aluminium sphere
    at 6.7 km/s, normal, on a 2 mm plate 30 mm wide), default numerics, evaluated
    ``after_contact`` [us] after the sphere's surface reaches the plate. Over the particles
    above :data:`SHOCKED_TEMPERATURE`: the median, 90th, 99th percentile and maximum
    temperature against the Rankine-Hugoniot temperature of the symmetric impact
    (up = V/2) from the EOS's own Hugoniot; ``errors`` holds each ratio minus 1.
    """
    from hybrid_fx.eos import EquationOfState
    from hybrid_fx.hugoniot import shock_state
    from hybrid_fx.solvers.bench import SHOT_SPEED, shot_scene

    wall0 = time.perf_counter()
    doc = shot_scene(cell_size, after_contact)
    end = doc["scene"]["end_time"]
    sim = _sim(comm, doc, density=density)
    integ = sim.integrator
    integ.run_until(end, on_step=_watch(sim))
    integ.evaluate()
    theta = np.concatenate(comm.allgather(sim.model.fields.temperature))
    hot = theta[theta > SHOCKED_TEMPERATURE]
    rh = shock_state(EquationOfState(ALUMINIUM.reference_table()), 0.5 * SHOT_SPEED)
    stats = {"median": float(np.median(hot)), "p90": float(np.percentile(hot, 90)),
             "p99": float(np.percentile(hot, 99)), "max": float(hot.max())} if hot.size \
        else dict.fromkeys(("median", "p90", "p99", "max"), float("nan"))
    n = comm.allreduce(sim.model.size_local)
    wall = comm.allreduce(time.perf_counter() - wall0, op=MPI.MAX)
    return _result(cell_size, n, wall, {f"{k}_temperature": v / rh.temperature - 1.0
                                        for k, v in stats.items()},
                   temperatures_kK=stats, rankine_hugoniot_kK=rh.temperature,
                   shocked_particles=int(hot.size), steps=integ.steps)
