"""The run pipeline: scene -> mesh -> particles -> model -> PETSc TS -> output."""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np
from mpi4py import MPI

from hybrid_fx import checkpoint, output
from hybrid_fx.diagnostics import cell_sizes_by_body
from hybrid_fx.elements.damage import FAILURE_CAUSES
from hybrid_fx.materials import Material
from hybrid_fx.model import Dissipation, NumericalBlowUp, ParticleModel
from hybrid_fx.particles.lattice import build_particles
from hybrid_fx.phases import PhaseModel
from hybrid_fx.scene import Scene
from hybrid_fx.solvers.integrator import Integrator
from hybrid_fx.step_bounds import StepBounds

log = logging.getLogger("hybrid_fx")
#: Steps between checks of the total energy against numerics.energy_alarm (one extra
#: right-hand side evaluation each: about 0.5% of the work with RK 2a).
ALARM_STEPS = 100
#: Steps between the ranks' checks for an interrupt (SIGINT, SIGTERM).
INTERRUPT_STEPS = 10


@dataclass
class Simulation:
    """A scene set up for time stepping on one rank (collective objects inside)."""

    scene: Scene
    model: ParticleModel
    integrator: Integrator
    material_names: list[str]
    setup_s: float
    phases: PhaseModel

    def active_terms(self) -> list[str]:
        """The physics terms this scene evaluates, for the log and the summary."""
        mats = self.scene.materials
        eos = sorted({f"{mats[n].eos.value} EOS ({n}{_table_note(mats[n])})"
                      for n in self.material_names})
        density = {
            "kernel": "kernel density eqs 1-5 (reference eq 4 + contact eq 5)",
            "deformation_gradient":
                "density max(eq 4, rho0/det F of the reference bonds) + contact eq 5",
            "affine_corrected":
                "density eq 4 corrected to rho0/det F under affine strain + contact eq 5",
        }[self.model.density_model.form]
        if self.model.density_model.contact_stiffening > 0:
            density += f", eq 5 stiffened (gamma = {self.model.density_model.contact_stiffening:g})"
        if self.model.density_model.contact_surface == "cell_faces":
            density += ", bodies meet at their cells' faces"
        terms = [density, "particle pressure forces dU0/dc", *eos]
        d = self.model.dissipation
        if d.linear > 0 or d.linear_contact > 0 or d.quadratic > 0:
            terms.append("numerical viscosity eq 27 (approaching pairs)")
        if d.conduction > 0:
            terms.append("numerical conduction eq 30")
        if self.model.elements is not None:
            strong = sorted(n for n in self.material_names if mats[n].shear_modulus > 0)
            law_eq = {"steps": "eq 24", "rate": "eq 25", "limit": "eq 26",
                      "tuler_butcher": "Tuler-Butcher integral"}
            laws = sorted(f"{law.value} ({law_eq[law.value]})"
                          for law in self.model.elements.laws)
            terms += [f"hex shear eq 12 ({', '.join(strong)})", "pyramid tension eq 11",
                      "plasticity eqs 16-22", "deviatoric damage eq 23 and melting",
                      f"normal damage: {', '.join(laws)}"]
        return terms


def _table_note(material: Material) -> str:
    """', FILE id N' for a tabulated EOS, else ''."""
    t = material.eos_table
    return f", {t.path} id {t.material_id}" if t is not None else ""


def set_up(comm: MPI.Comm, scene: Scene, *, petsc_options: dict[str, str] | None = None
           ) -> Simulation:
    """Mesh the scene, place particles, build the model and the integrator; collective."""
    from hybrid_fx.geometry.scene_mesh import scene_mesh

    t0 = time.perf_counter()
    mesh, cell_body = scene_mesh(comm, scene)
    names = list(scene.materials)
    body_material = np.array([names.index(b.material) for b in scene.bodies], dtype=np.int32)
    density = np.array([scene.materials[n].density for n in names])
    particles = build_particles(comm, mesh, cell_body, body_material=body_material,
                                material_density=density)
    num = scene.numerics
    model = ParticleModel(comm, particles, [scene.materials[n] for n in names],
                          dissipation=Dissipation.of(num),
                          density=num.density, viscosity_update=num.viscosity_update,
                          contact_stiffening=num.contact_stiffening,
                          contact_surface=num.contact_surface)
    velocities = np.array([b.velocity.vector for b in scene.bodies])[particles.body]
    y0 = model.initial_state(velocities)
    integ = Integrator(comm, model, y0, scheme=num.scheme, cfl=num.cfl,
                       viscous_safety=num.viscous_safety, petsc_options=petsc_options,
                       step_bins=num.step_bins)
    phases = PhaseModel([scene.materials[n] for n in names], model.eos)
    return Simulation(scene, model, integ, names, time.perf_counter() - t0, phases)


def frame_fields(sim: Simulation, y: np.ndarray) -> dict[str, np.ndarray]:
    """Per-particle output columns at state y (the model must have been evaluated at y)."""
    ps = sim.model.particles
    f = sim.model.fields
    assert f is not None
    molten, vapour = sim.phases.fractions(ps.material, sim.model.entropy(y) / ps.mass)
    return {
        "position": y[:, :3], "velocity": y[:, 3:6] / ps.mass[:, None], "density": f.rho,
        "pressure": f.pressure, "temperature": f.temperature, "material": ps.material,
        "body": ps.body, "mass": ps.mass, "molten_fraction": molten, "vapour_fraction": vapour,
    }


def _totals(sim: Simulation, y: np.ndarray) -> dict[str, Any]:
    kinetic, internal = sim.model.energies(y)
    comm = sim.model.comm
    mass = comm.allreduce(float(sim.model.particles.mass.sum()), op=MPI.SUM)
    scale = comm.allreduce(float(np.linalg.norm(y[:, 3:6], axis=1).sum()), op=MPI.SUM)
    return {"kinetic": kinetic, "internal": internal, "total": kinetic + internal,
            "momentum": sim.model.momentum(y), "momentum_scale": scale, "mass": mass}


class _Interrupt:
    """SIGINT/SIGTERM set a flag that the ranks agree on between steps (no torn output).

    A signal handler only notes the signal; the run loop asks every INTERRUPT_STEPS steps
    whether any rank got one (one small allreduce), so all ranks stop at the same step and
    write the last frame and the summary together. Handlers are installed only in the main
    thread and restored afterwards.
    """

    def __init__(self) -> None:
        import signal
        import threading

        self.flag = False
        self._old: dict[int, Any] = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._note)

    def _note(self, signum: int, frame: Any) -> None:
        self.flag = True

    def agreed(self, comm: MPI.Comm) -> bool:
        """Whether any rank was signalled; collective."""
        return bool(comm.allreduce(int(self.flag), op=MPI.MAX))

    def restore(self) -> None:
        import signal

        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old = {}


def _check_energy(sim: Simulation, start: dict[str, Any], alarm: float) -> None:
    """Stop (NumericalBlowUp) if the total energy drifted by more than ``alarm``; collective.

    A run can go wrong without a NaN: a step too long at first contact pumps energy in
    (docs/stability.md). The diagnosis gives the drift, the time and the extreme particles.
    """
    integ = sim.integrator
    y = integ.state()
    integ.evaluate()
    total = sum(sim.model.energies(y))
    drift = abs(total - start["total"]) / abs(start["total"])
    if drift > alarm:
        raise NumericalBlowUp(
            f"total energy drifted by {drift:.3g} of its initial value at t = "
            f"{integ.time:.6g} us (step {integ.steps}), beyond numerics.energy_alarm = "
            f"{alarm:g}; {sim.model.extremes(y)}")


def every_steps(period: int, steps: int, *, at_start: bool) -> Callable[[int], bool]:
    """A test, true once each time the step count reaches a new multiple of ``period``.

    A step by bins is a cycle of several finest steps, so the count may pass a multiple
    without landing on it. ``at_start``: the count it starts from (``steps``) counts when
    it is a multiple.
    """
    last = [steps // period - (1 if at_start and steps % period == 0 else 0)]

    def due(now: int) -> bool:
        if now // period > last[0]:
            last[0] = now // period
            return True
        return False

    return due


def energy_watch(sim: Simulation, start_total: float | None = None
                 ) -> Callable[[float], None]:
    """The energy alarm, as an ``on_step`` of ``Integrator.run_until``; collective.

    The callback checks the drift of the total energy from ``start_total`` [Mbar cm3]
    every :data:`ALARM_STEPS` steps against ``numerics.energy_alarm`` (0: never) and raises
    :class:`NumericalBlowUp` beyond it. Without ``start_total`` the current state's total
    is the start (one evaluation). :func:`run` and the verification problems, which step
    the integrator themselves, use it: neither may carry on past a run that blew up.
    """
    integ = sim.integrator
    alarm = sim.scene.numerics.energy_alarm
    if start_total is None:
        integ.evaluate()
        start_total = sum(sim.model.energies(integ.state()))
    start = {"total": start_total}
    due = every_steps(ALARM_STEPS, integ.steps, at_start=False)

    def on_step(_dt: float) -> None:
        if alarm > 0 and due(integ.steps):
            _check_energy(sim, start, alarm)

    return on_step


def run(comm: MPI.Comm, scene: Scene, out: Path, *, overwrite: bool = False,
        restart: bool = False, progress: bool = True,
        petsc_options: dict[str, str] | None = None, max_steps: int | None = None
        ) -> dict[str, Any]:
    """Run a scene to its end time, writing XDMF/HDF5, PNG and summary.json; collective.

    ``max_steps`` stops the run once the step count reaches it (status "step limit"), with
    a final frame. With ``restart`` the run goes on from the checkpoint in ``out`` (written
    with every frame) and appends to its series; its steps, times and energy error count
    from the run's true start.

    Returns:
        The summary (on every rank).

    Raises:
        OutputError: If ``out`` exists and is not empty (before anything is computed).
        CheckpointError: With ``restart``, if ``out`` holds no checkpoint of this scene
            (raised on every rank before any collective call).
        NumericalBlowUp: After writing the last good frame and the summary.
    """
    wall0 = time.perf_counter()
    ckpt = checkpoint.read(out, scene) if restart else None
    if ckpt is None:
        output.prepare_folder(comm, out, overwrite=overwrite)
    sim = set_up(comm, scene, petsc_options=petsc_options)
    model, integ = sim.model, sim.integrator
    before = {"wall_s": 0.0, "solve_s": 0.0, "legs": 0}
    if ckpt is not None:
        before = _restore(sim, ckpt)
    n_global = comm.allreduce(model.size_local, op=MPI.SUM)
    log.info("scene %s: %d particles on %d rank(s), %d material(s)", scene.name, n_global,
             comm.size, len(sim.material_names))
    log.info("active terms: %s", "; ".join(sim.active_terms()))
    sizes = cell_sizes_by_body(comm, model.particles, [b.name for b in scene.bodies])
    smallest = min(sizes, key=lambda name: sizes[name]["min"])
    log.info("cell sizes (4 h_p / sqrt 3, median and smallest): %s; the smallest, %.4g cm, "
             "in %s", ", ".join(f"{k} {v['median']:.4g}/{v['min']:.4g} cm"
                                for k, v in sizes.items()), sizes[smallest]["min"], smallest)
    log.info("time integration: %s, CFL %.3g, %s, to %.4g us",
             "PETSc TS kick-drift-kick (TSPYTHON)" if integ.scheme == "kdk"
             else f"PETSc TS RK '{integ.scheme}'", integ.cfl,
             ("viscosity relaxed around each step (no viscous step bound)"
              if model.viscosity_update == "kick"
              else f"viscous safety {integ.viscous_safety:.3g}"), scene.end_time)
    if integ.bins is not None and comm.rank == 0:  # once, not per rank
        log.warning("numerics.step_bins = %d: step bins are experimental (slower than one "
                    "global step and less accurate on the shots measured, docs/step_bins.md)",
                    integ.bins.max_level)
    until = None if ckpt is None else float(ckpt.scalars["time_us"])
    series = output.ParticleSeries(comm, out, resume_until=until)
    cells = (output.ParticleSeries(comm, out, "elements", cells=True, resume_until=until)
             if model.elements is not None else None)

    # The energy error against simulated and solve time, one entry per frame (the
    # earlier legs' entries come back with a restart).
    # The checkpoint is written right after its frame's entry, so its history ends there.
    history: list[dict[str, float]] = (
        [] if ckpt is None else list(ckpt.scalars.get("energy_history", [])))

    def write_frame(y: np.ndarray, next_frame: float) -> None:
        series.write(integ.time, model.particles.key, frame_fields(sim, y))
        if cells is not None and model.elements is not None:
            cells.write(integ.time, *model.elements.frame(np.ascontiguousarray(y[:, :3])))
        now = time.perf_counter()
        solve_s = before["solve_s"] + now - solve0
        history.append(_history_entry(sim, y, start, solve_s))
        _write_checkpoint(sim, out, y, start=start, next_frame=next_frame,
                          before={**before, "wall_s": before["wall_s"] + now - wall0,
                                  "solve_s": solve_s}, history=history)

    y = integ.state()
    integ.evaluate()
    solve0 = time.perf_counter()
    if ckpt is None:
        start = _totals(sim, y)
        next_frame = scene.output_interval
        write_frame(y, next_frame)
    else:
        start = {**ckpt.scalars["start"],
                 "momentum": np.asarray(ckpt.scalars["start"]["momentum"])}
        next_frame = float(ckpt.scalars["next_frame"])
        log.info("restarted from %s at t = %.6g us, step %d", out / checkpoint.FILE,
                 integ.time, integ.steps)
        if comm.rank == 0 and (out / "analysis.json").exists():  # once, not per rank
            log.warning("%s is of the earlier leg: run 'hybrid-fx analyze' again when this "
                        "one ends", out / "analysis.json")
    bar = _progress(comm, scene.end_time, start=integ.time, enabled=progress)
    status, diagnosis = "completed", None
    watch = energy_watch(sim, start["total"])
    interrupt = _Interrupt()
    ask = every_steps(INTERRUPT_STEPS, integ.steps, at_start=True)
    try:
        while integ.time < scene.end_time * (1 - 1e-12):
            if max_steps is not None and integ.steps >= max_steps:
                status = "step limit"
                break
            if ask(integ.steps) and interrupt.agreed(comm):
                status = "interrupted"
                log.warning("run interrupted at t = %.6g us: writing the last frame and the "
                            "summary", integ.time)
                break
            if integ.steps >= scene.numerics.max_steps:
                raise NumericalBlowUp(f"reached numerics.max_steps = "
                                      f"{scene.numerics.max_steps} at t = {integ.time:.6g} us")
            target = min(next_frame, scene.end_time)
            dt = integ.step(max_dt=target - integ.time,
                            max_steps=None if max_steps is None else max_steps - integ.steps)
            if bar is not None:
                bar.update(dt)
            watch(dt)
            if integ.time >= target * (1 - 1e-12):
                y = integ.state()
                integ.evaluate()
                next_frame += scene.output_interval
                write_frame(y, next_frame)
    except NumericalBlowUp as err:
        status, diagnosis = "diverged", str(err)
        log.error("run stopped: %s; the output keeps the last good frame", err)
    finally:
        interrupt.restore()
    solve_s = time.perf_counter() - solve0
    if bar is not None:
        bar.close()
    y = integ.state()
    finished = status != "diverged"
    if finished:
        integ.evaluate()
        if series.last_time < integ.time:
            write_frame(y, next_frame)
    end = _totals(sim, y) if finished else start
    summary = _summary(sim, start, end, n_global=n_global, cells=sizes,
                       solve_s=before["solve_s"] + solve_s,
                       wall_s=before["wall_s"] + time.perf_counter() - wall0, status=status,
                       diagnosis=diagnosis)
    summary["legs"] = before["legs"] + 1
    summary["energy_history"] = history
    if finished:
        _picture(sim, out, y)
    output.write_summary(comm, out / "summary.json", summary)
    log.info("done: %d steps, %.4g us in %.1f s; energy error %.3e, momentum error %.3e",
             summary["steps"], summary["sim_time_us"], summary["wall_s"],
             summary["energy_rel_error"], summary["momentum_rel_error"])
    if diagnosis is not None:
        raise NumericalBlowUp(diagnosis)
    return summary


def _element_totals(sim: Simulation) -> dict[str, Any]:
    """The summary's element counts and energies, failures named by body and cause; collective."""
    el = sim.model.elements
    if el is None:
        return {"elements": 0, "failed_elements": 0, "plastic_work": 0.0, "damage_energy": 0.0,
                "failed_elements_by_cause": {}}
    totals = el.totals()
    counts = totals.pop("failed_by_cause")
    names = [b.name for b in sim.scene.bodies]
    return {**totals, "failed_elements_by_cause": {
        names[k]: dict(zip(FAILURE_CAUSES, row, strict=True))
        for k, row in enumerate(counts) if any(row)}}


def _history_entry(sim: Simulation, y: np.ndarray, start: dict[str, Any],
                   solve_s: float) -> dict[str, float]:
    """One frame's entry of the energy history; collective (the state's energies)."""
    kinetic, internal = sim.model.energies(y)
    return {"time_us": sim.integrator.time, "steps": sim.integrator.steps, "solve_s": solve_s,
            "kinetic": kinetic, "internal": internal,
            "energy_rel_error": abs(kinetic + internal - start["total"]) / abs(start["total"])}


def _write_checkpoint(sim: Simulation, out: Path, y: np.ndarray, *, start: dict[str, Any],
                      next_frame: float, before: dict[str, Any],
                      history: list[dict[str, float]]) -> None:
    """The checkpoint of state y (just written as a frame); collective."""
    model, integ = sim.model, sim.integrator
    comm = model.comm
    # The bounds the next step will use: global minima over this step's evaluations.
    bounds = model.step_bounds.pending.reduce(comm)
    el = model.elements
    totals = el.totals() if el is not None else {}
    scalars = {
        "time_us": integ.time, "steps": integ.steps, "next_frame": next_frame,
        "start": {**start, "momentum": np.asarray(start["momentum"]).tolist()},
        "bounds": dataclasses.asdict(bounds),
        "bound_counts": dict(integ.bound_counts),
        "plastic_work": totals.get("plastic_work", 0.0),
        "damage_energy": totals.get("damage_energy", 0.0),
        "failed_by_cause": totals.get("failed_by_cause"),
        "max_tension": comm.allreduce(el.max_tension if el is not None else 0.0, op=MPI.MAX),
        "wall_s": before["wall_s"], "solve_s": before["solve_s"], "legs": before["legs"] + 1,
        "energy_history": history,
    }
    checkpoint.write(comm, out, scene=sim.scene, key=model.particles.key, y=y,
                     evaluated=integ.evaluated_state,
                     elements=el.checkpoint() if el is not None else None, scalars=scalars)


def _restore(sim: Simulation, ckpt: checkpoint.Checkpoint) -> dict[str, Any]:
    """Put the checkpoint's state into the model and the integrator; the earlier legs' times.

    Collective (a kick-drift-kick run evaluates the model once).
    """
    model, integ = sim.model, sim.integrator
    sc = ckpt.scalars
    if model.elements is not None:
        first = model.comm.rank == 0  # the energy totals are global: one rank carries them
        model.elements.restore(ckpt.element_key, ckpt.elements,
                               plastic_work=sc["plastic_work"] if first else 0.0,
                               damage_energy=sc["damage_energy"] if first else 0.0,
                               max_tension=sc["max_tension"],
                               failure_counts=sc.get("failed_by_cause") if first else None)
    # A kick-drift-kick run evaluates again where its last step did (none before its first
    # step), with the element state already restored; the scene's fingerprint has already
    # matched the scheme.
    integ.restore(ckpt.rows(model.particles.key), time=float(sc["time_us"]),
                  steps=int(sc["steps"]), evaluated=ckpt.evaluated_rows(model.particles.key))
    integ.bound_counts.update(sc["bound_counts"])
    model.step_bounds.pending = StepBounds(**sc["bounds"])
    return {"wall_s": float(sc["wall_s"]), "solve_s": float(sc["solve_s"]),
            "legs": int(sc["legs"])}


def _summary(sim: Simulation, start: dict, end: dict, *, n_global: int,
             cells: dict[str, dict[str, float]], solve_s: float,
             wall_s: float, status: str, diagnosis: str | None) -> dict[str, Any]:
    from hybrid_fx.shapes import analytic_volume

    comm, model, integ = sim.model.comm, sim.model, sim.integrator
    steps = integ.steps
    geometric_mass = sum(analytic_volume(b) * sim.scene.materials[b.material].density
                         for b in sim.scene.bodies)
    return {
        "status": status,
        "diagnosis": diagnosis,
        "scene": sim.scene.name,
        "particles": n_global,
        "cell_sizes_cm": cells,
        "ranks": comm.size,
        "threads_per_rank": numba.get_num_threads(),
        "steps": steps,
        "sim_time_us": integ.time,
        "wall_s": wall_s,
        "setup_s": sim.setup_s,
        "solve_s": solve_s,
        "particle_steps_per_s": n_global * steps / solve_s if solve_s > 0 else 0.0,
        "energy_initial": start["total"],
        "energy_final": end["total"],
        "energy_rel_error": abs(end["total"] - start["total"]) / abs(start["total"]),
        "kinetic_final": end["kinetic"],
        "internal_final": end["internal"],
        "momentum_rel_error": float(np.linalg.norm(end["momentum"] - start["momentum"])
                                    / start["momentum_scale"]) if start["momentum_scale"]
        else 0.0,
        "mass_rel_error": abs(end["mass"] - start["mass"]) / start["mass"],
        "mass_vs_geometry_rel_error": (start["mass"] - geometric_mass) / geometric_mass,
        "halo_particles": comm.allreduce(model.max_halo, op=MPI.MAX),
        **_element_totals(sim),
        "neighbour_rebuilds": model.rebuilds,
        "rhs_evaluations": model.evaluations,
        "scheme": integ.scheme,
        "cfl": integ.cfl,
        "viscous_safety": integ.viscous_safety,
        "viscosity_update": model.viscosity_update,
        "steps_set_by": dict(integ.bound_counts),
        "step_bins": _bins_summary(sim, n_global),
        "active_terms": sim.active_terms(),
        "materials": {n: {"eos": m.eos.value, "source": m.source,
                          "vaporisation_data": m.tillotson is not None,
                          "damage_law": m.damage_law.value,
                          **({"eos_table": dataclasses.asdict(m.eos_table)}
                             if m.eos_table is not None else {}),
                          **({"tuler_butcher": dataclasses.asdict(m.tuler_butcher)}
                             if m.tuler_butcher is not None else {})}
                      for n, m in ((n, sim.scene.materials[n]) for n in sim.material_names)},
        "units": "cm, g, us, Mbar, kK; energy in Mbar cm3 (1e5 J)",
        "bodies": body_records(sim.scene),
    }


def _bins_summary(sim: Simulation, n_global: int) -> dict[str, Any] | None:
    """What step bins did: particle updates against a global step's; collective (or None)."""
    integ = sim.integrator
    bins = integ.bins
    if bins is None:
        return None
    comm = sim.model.comm
    updates = comm.allreduce(bins.updates, op=MPI.SUM)
    # The finest steps of this leg only (a restarted run's earlier legs are not counted).
    global_updates = n_global * (integ.steps - bins.first_step)
    return {"largest_bin": bins.max_level, "largest_bin_used": bins.largest_used,
            "cycles": bins.cycles, "particle_updates": updates,
            "particle_updates_global_step": global_updates,
            "update_fraction": updates / global_updates if global_updates else 1.0,
            "refined_particle_steps": comm.allreduce(bins.refined, op=MPI.SUM),
            "regroups": bins.regroups,
            "headroom_spent_particle_steps": comm.allreduce(bins.headroom_spent, op=MPI.SUM)}


def body_records(scene: Scene) -> list[dict[str, Any]]:
    """Each body's shape, role and placement, for summary.json (read by ``analyze``).

    A plate's normal is turned, if need be, to face the projectile (the first body whose
    role is "projectile"), so that its front face is ``center + thickness / 2 * normal``.
    """
    from hybrid_fx.shapes import Cylinder, Plate, Sphere, shape_name

    shots = [b for b, role in zip(scene.bodies, scene.roles, strict=True)
             if role == "projectile"]
    out: list[dict[str, Any]] = []
    for body, role in zip(scene.bodies, scene.roles, strict=True):
        rec: dict[str, Any] = {"name": body.name, "shape": shape_name(body), "role": role,
                               "material": body.material, "center": list(body.center)}
        if isinstance(body, Plate):
            n = np.asarray(body.normal)
            if shots and np.dot(n, np.subtract(shots[0].center, body.center)) < 0:
                n = -n
            rec.update(normal=n.tolist(), in_plane_x=list(body.in_plane_x),
                       thickness=body.thickness, size=list(body.size))
        elif isinstance(body, Sphere):
            rec["radius"] = body.radius
        elif isinstance(body, Cylinder):
            rec.update(radius=body.radius, inner_radius=body.inner_radius,
                       length=body.length, axis=list(body.axis))
        out.append(rec)
    return out


def _picture(sim: Simulation, out: Path, y: np.ndarray) -> None:
    comm, model = sim.model.comm, sim.model
    fields = frame_fields(sim, y)
    data = output.gather_sorted(comm, model.particles.key, {"position": fields["position"],
                                                            "velocity": fields["velocity"]})
    if data is not None:
        speed = np.linalg.norm(data["velocity"], axis=1) * 10.0  # cm/us -> km/s
        output.particle_picture(out / "particles_final.png", data["position"], speed,
                                label="speed [km/s]")
    if model.elements is not None:
        key, cells = model.elements.frame(np.ascontiguousarray(y[:, :3]))
        data = output.gather_sorted(comm, key, {"corners": cells["corners"],
                                                "plastic_strain": cells["plastic_strain"]})
        if data is not None and data["corners"].shape[0] > 0:
            output.element_picture(out / "elements_final.png", data["corners"],
                                   data["plastic_strain"], label="plastic strain")


def _progress(comm: MPI.Comm, total: float, *, start: float = 0.0, enabled: bool):
    if comm.rank != 0 or not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=start, unit="us", unit_scale=False, mininterval=1.0,
                bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} us [{elapsed}<{remaining}]")
