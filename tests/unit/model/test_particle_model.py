"""The particle right-hand side: exact gradient, conservation (serial and under mpirun)."""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import set_up
from hybrid_fx.verification.problems import NO_LINEAR_VISCOSITY
from tests.conftest import plate_scene, squeezed_state

#: Numerics with no viscosity (bonds' and contacts') and no conduction: U0 alone.
NO_DISSIPATION = {**NO_LINEAR_VISCOSITY, "viscosity_quadratic": 0.0, "conduction": 0.0}


def assert_force_is_minus_gradient(model, y, force, keys):
    """-dU0/dc by central differences (step 1e-7 cm) matches ``force`` to 1e-6 in the
    three coordinates of each particle of ``keys`` (6 keys, wherever they are owned)."""
    comm = model.comm
    ps = model.particles

    def energy(state):
        model.rates(0.0, state)
        return model.energies(state)[1]

    checked = 0
    for key in keys:
        here = np.flatnonzero(ps.key == key)
        for d in range(3):
            e = 1e-7
            yp, ym = y.copy(), y.copy()
            if here.size:
                yp[here[0], d] += e
                ym[here[0], d] -= e
            g = (energy(yp) - energy(ym)) / (2 * e)
            f = comm.allreduce(float(force[here[0], d]) if here.size else 0.0)
            assert f == pytest.approx(-g, rel=1e-6, abs=1e-9)
            checked += 1
    assert checked == 18


@pytest.mark.parametrize("density, scale, stiffening",
                         [("kernel", (0.84, 0.84, 0.84), 0.0),
                          ("deformation_gradient", (0.97, 0.95, 0.84), 0.0),
                          ("affine_corrected", (0.97, 0.95, 0.84), 0.0),
                          ("affine_corrected", (0.97, 0.95, 0.84), 10.0)],
                         ids=["kernel", "deformation_gradient", "affine_corrected",
                              "stiffened_contact"])
def test_forces_are_the_exact_gradient_of_the_stored_energy(density, scale, stiffening):
    # Given compressed, jittered blocks in contact (eq 4 and eq 5 terms both active; with the
    # deformation-gradient density, a nearly uniaxial compression where rho0 / det F beats
    # eq 4 for most particles) with random entropies, When U0 is differenced in one
    # particle's coordinates, Then -dU0/dc matches the force to 1e-6 (central differences,
    # step 1e-7 cm).
    comm = MPI.COMM_WORLD
    sim = set_up(comm, parse_scene(plate_scene(**NO_DISSIPATION, density=density,
                                               contact_stiffening=stiffening)))
    model = sim.model
    ps = model.particles
    y = squeezed_state(sim, centre=[0, 0, 0.26], scale=scale, jitter=2e-3, seed=7)
    force = model.rates(0.0, y)[:, 3:6]
    assert comm.allreduce(int(np.count_nonzero(model.r0 == 0))) > 0  # eq 5 pairs exist
    if density != "kernel":
        # Both reference densities are in play: the stencil's for most particles, eq 4 for
        # the rest.
        n_f = comm.allreduce(model.density_model.stencil_count)
        assert 0.5 * comm.allreduce(ps.size_local) < n_f < comm.allreduce(ps.size_local)
    all_keys = np.sort(np.concatenate(comm.allgather(ps.key)))
    assert_force_is_minus_gradient(model, y, force, all_keys[:: len(all_keys) // 6][:6])


def _faces_touching(contact_surface):
    """The blocks of plate_scene with their faces 0.1 mm apart (a tenth of a cell)."""
    doc = plate_scene(**NO_DISSIPATION, contact_surface=contact_surface)
    doc["bodies"][1]["center"] = [0, 0, 0.41]
    return doc


def test_bodies_may_start_with_touching_faces_only_where_they_meet_at_cell_faces():
    # Eq 5 between every pair reaches 2 h = 0.87 cells: faces 0.1 mm apart are refused.
    # At cell faces the face corners meet as one corner, and the closest pairs that count
    # (corner on the other body's centre) are sqrt(0.06^2 + 2 0.05^2) = 0.093 cm apart.
    from hybrid_fx.model.particle_model import InitialContact

    with pytest.raises(InitialContact, match="within the contact kernel's reach"):
        set_up(MPI.COMM_WORLD, parse_scene(_faces_touching("particles")))
    set_up(MPI.COMM_WORLD, parse_scene(_faces_touching("cell_faces")))


def test_forces_are_the_exact_gradient_where_bodies_meet_at_cell_faces():
    # Given the blocks with touching faces compressed across them (z by 0.84 about the
    # interface, x and y by 0.97 and 0.95, jittered): face corners of the two bodies 0.08 mm
    # apart (no eq 5 term), corners 0.5 mm from the other body's centres (eq 5 on), When U0
    # is differenced in one particle's coordinates, Then -dU0/dc matches the force to 1e-6.
    comm = MPI.COMM_WORLD
    sim = set_up(comm, parse_scene(_faces_touching("cell_faces")))
    model = sim.model
    ps = model.particles
    y = squeezed_state(sim, centre=[0, 0, 0.205], scale=[0.97, 0.95, 0.84], jitter=1e-4,
                       seed=11)
    force = model.rates(0.0, y)[:, 3:6]
    nb = model.nbr
    xl = nb.local(y[:, :3])
    r = np.linalg.norm(xl[nb.pi] - xl[nb.pj], axis=1)
    across = nb.body[nb.pi] != nb.body[nb.pj]
    h = nb.columns[2]
    within = r < 2 * np.minimum(h[nb.pi], h[nb.pj])
    # Both kinds of pair are in play: corners meeting as one, and eq 5 across the faces.
    assert comm.allreduce(int(np.count_nonzero(across & within & (nb.r0 == -1.0)))) > 0
    assert comm.allreduce(int(np.count_nonzero(across & within & (nb.r0 == 0.0)))) > 0
    # The face corners (z near the interface) along the column's axis, and others.
    all_keys = np.sort(np.concatenate(comm.allgather(ps.key)))
    face = np.concatenate(comm.allgather(ps.key[np.abs(ps.x[:, 2] - 0.205) < 0.01]))
    keys = [*np.sort(face)[:: max(1, len(face) // 4)][:4], *all_keys[:: len(all_keys) // 2][:2]]
    assert_force_is_minus_gradient(model, y, force, keys)


def run_steps(sim, steps):
    integ = sim.integrator
    integ.evaluate()
    y0 = integ.state()
    e0 = sum(sim.model.energies(y0))
    p0 = sim.model.momentum(y0)
    for _ in range(steps):
        integ.step()
    integ.evaluate()
    y1 = integ.state()
    return e0, p0, sum(sim.model.energies(y1)), sim.model.momentum(y1), y1


def test_momentum_is_conserved_to_round_off_with_viscosity_and_conduction():
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    doc["bodies"][1]["velocity"]["speed"] = "3 km/s"
    sim = set_up(comm, parse_scene(doc))
    _, p0, _, p1, y1 = run_steps(sim, 60)
    scale = comm.allreduce(float(np.abs(y1[:, 3:6]).sum()))
    # round-off: 60 steps of sums over ~10 pairs per particle, relative to sum |p_i|
    assert np.abs(p1 - p0).max() < 1e-13 * scale


def test_energy_drift_below_1e_4_over_1000_small_steps_without_dissipation():
    # Given viscosity and conduction off, RK4 and a small step (CFL 0.02), When two blocks
    # collide at 500 m/s for 1000 steps (a tenth of the energy becomes internal),
    # Then |H(t) - H(0)| / H(0) < 1e-4. The error is first order in the step, not fourth: the
    # eq 4 kernel has a kink at r = r0 where the lattice sits at rest (docs/method.md).
    comm = MPI.COMM_WORLD
    doc = plate_scene(**NO_DISSIPATION, scheme="4", cfl=0.02)
    sim = set_up(comm, parse_scene(doc))
    e0, _, e1, _, _ = run_steps(sim, 1000)
    _, internal = sim.model.energies(sim.integrator.state())
    assert internal > 0.05 * e0  # the collision really converts energy
    assert abs(e1 - e0) / e0 < 1e-4


def test_dissipation_goes_to_entropy_and_total_entropy_grows():
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    doc["bodies"][1]["velocity"]["speed"] = "5 km/s"
    sim = set_up(comm, parse_scene(doc))
    s0 = comm.allreduce(float(sim.model.entropy(sim.integrator.state()).sum()))
    run_steps(sim, 80)
    s1 = comm.allreduce(float(sim.model.entropy(sim.integrator.state()).sum()))
    assert s0 == 0.0 and s1 > 0.0


def test_a_non_finite_state_stops_with_a_diagnosis_naming_the_particle():
    from hybrid_fx.model import NumericalBlowUp

    comm = MPI.COMM_WORLD
    sim = set_up(comm, parse_scene(plate_scene()))
    y = sim.integrator.state()
    keys = np.concatenate(comm.allgather(sim.model.particles.key))
    victim = int(np.sort(keys)[len(keys) // 2])
    here = sim.model.particles.key == victim
    y[here, 4] = np.nan
    with pytest.raises(NumericalBlowUp,
                       match=rf"non-finite momentum of particle {victim} at t = 0.5 us \(body"):
        sim.model.rates(0.5, y)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_blow_up_names_the_first_non_finite_derived_field_before_it():
    # Given a finite state with one particle moved onto its nearest (reference) neighbour,
    # 1e-110 cm away, so that eq 4's (r0/r)^3 overflows, When it is evaluated, Then no error
    # yet (the state is finite) but the model remembers which field went non-finite first
    # (the density of the victim or of the neighbour it sits on: both overflow); the later
    # non-finite state's diagnosis quotes it.
    from hybrid_fx.model import NumericalBlowUp

    comm = MPI.COMM_WORLD
    sim = set_up(comm, parse_scene(plate_scene()))
    model = sim.model
    y = sim.integrator.state()
    keys = np.concatenate(comm.allgather(model.particles.key))
    victim = int(np.sort(keys)[len(keys) // 3])
    here = model.particles.key == victim
    xs = np.concatenate(comm.allgather(y[:, :3]))
    mine = xs[np.argsort(keys)][np.searchsorted(np.sort(keys), victim)]
    d = np.linalg.norm(xs - mine, axis=1)
    d[d == 0] = np.inf
    y[here, :3] = xs[np.argmin(d)] + 1e-110
    neighbour = int(keys[np.argmin(d)])
    model.rates(0.0, y)
    noted = comm.allreduce(model.first_bad_field, op=MPI.MAX)
    assert noted.startswith("density of particle ")
    assert any(f"of particle {k} at t = 0 us" in noted for k in (victim, neighbour))
    y[here, 3] = np.inf
    with pytest.raises(NumericalBlowUp, match="first non-finite derived field: "):
        model.rates(0.1, y)


def test_petsc_options_choose_the_scheme():
    # Given the default scene (kick-drift-kick, a TS of type python), When --petsc asks for
    # RK 3bs, Then the TS is PETSc's RK with that type and its first step takes the bounds
    # evaluation and its four stages (Bogacki-Shampine); kick-drift-kick takes the opening
    # rates, then one evaluation per step.
    comm = MPI.COMM_WORLD
    sim = set_up(comm, parse_scene(plate_scene()), petsc_options={"ts_type": "rk",
                                                                   "ts_rk_type": "3bs"})
    assert sim.integrator.scheme == "3bs" and sim.integrator.ts.getType() == "rk"
    before = sim.model.evaluations
    sim.integrator.step()
    assert sim.integrator.steps == 1 and sim.model.evaluations - before == 1 + 4
    kdk = set_up(comm, parse_scene(plate_scene()))
    assert kdk.integrator.scheme == "kdk" and kdk.integrator.ts.getType() == "python"
    before = kdk.model.evaluations
    for _ in range(3):
        kdk.integrator.step()
    assert kdk.model.evaluations - before == 1 + 3  # the opening rates, then one per step


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_non_finite_element_state_stops_the_step_naming_the_element():
    # Given one element's plastic strain set to NaN (on the first rank that owns elements),
    # When the once-per-step element update runs, Then every rank raises with the quantity,
    # the element (its centre particle's key) and the time.
    from hybrid_fx.model import NumericalBlowUp

    comm = MPI.COMM_WORLD
    sim = set_up(comm, parse_scene(plate_scene()))
    model = sim.model
    integ = sim.integrator
    integ.evaluate()
    terms = model.elements
    owner = comm.allreduce(comm.rank if terms.size_local else comm.size, op=MPI.MIN)
    key = -1
    if comm.rank == owner:
        terms.state.Ep[0, 0, 1] = np.nan
        key = int(model.particles.key[terms.conn[0, 8]])
    key = comm.allreduce(key, op=MPI.MAX)
    with pytest.raises(NumericalBlowUp, match=f"non-finite plastic strain of the element with "
                                              f"centre particle {key} at t = 0.25 us"):
        model.after_step(integ.state(), 1e-3, 0.25)


@pytest.mark.parametrize("tau_damping", [1e-3, 0.3, 30.0])
def test_the_viscous_relaxation_keeps_energy_and_momentum_to_round_off(tau_damping):
    # Given blocks colliding at 3 km/s with the viscosity in the kicks, after 15 steps, When
    # the viscous pairs are relaxed at fixed positions for 1e-3, 0.3 and 30 times the
    # stiffest viscous time, Then kinetic energy is lost, the total energy (kinetic plus
    # internal, the heat credited to the entropy variable) and the momentum are unchanged to
    # round-off, on one rank and on two.
    comm = MPI.COMM_WORLD
    doc = plate_scene(viscosity_update="kick")
    doc["bodies"][1]["velocity"]["speed"] = "3 km/s"
    sim = set_up(comm, parse_scene(doc))
    model = sim.model
    for _ in range(15):
        sim.integrator.step()
    y = sim.integrator.state()
    model.rates(0.0, y)
    k0, u0 = model.energies(y)
    p0 = model.momentum(y)
    d_max = comm.allreduce(float(model.viscous.damping.max(initial=0.0)), op=MPI.MAX)
    assert d_max > 0
    dp, dx = model.viscous_relaxation(y, tau_damping / d_max)
    y1 = y.copy()
    y1[:, 3:6] += dp
    y1[:, 6] += dx
    assert comm.allreduce(int(np.count_nonzero(dx < 0))) == 0  # nobody is cooled
    model.rates(0.0, y1)
    k1, u1 = model.energies(y1)
    assert k1 < k0 * (1 - 1e-9)
    assert k1 + u1 == pytest.approx(k0 + u0, rel=1e-13)
    scale = comm.allreduce(float(np.abs(y[:, 3:6]).sum()))
    assert np.abs(model.momentum(y1) - p0).max() < 1e-14 * scale


def test_a_stiff_viscosity_in_the_kicks_runs_at_the_wave_step():
    # Given a viscosity 40 times the default's (C0 = 20), When the blocks collide at 3 km/s
    # for 0.3 us with the viscosity in the kicks, Then no step is set by the viscous rate,
    # steps reach 10 times that explicit bound, and the run stays stable and keeps its energy
    # to 1e-2; the explicit viscosity at the default safety would need the smaller step.
    comm = MPI.COMM_WORLD
    doc = plate_scene(viscosity_update="kick", viscosity_linear=20.0)
    doc["bodies"][1]["velocity"]["speed"] = "3 km/s"
    sim = set_up(comm, parse_scene(doc))
    integ = sim.integrator
    integ.evaluate()
    e0 = sum(sim.model.energies(integ.state()))
    ratios = []
    while integ.time < 0.3:
        dt = integ.step()
        d_max = comm.allreduce(float(sim.model.viscous.damping.max(initial=0.0)), op=MPI.MAX)
        ratios.append(dt * d_max)
    integ.evaluate()
    e1 = sum(sim.model.energies(integ.state()))
    assert "rate" not in integ.bound_counts
    assert max(ratios) > 10 * 0.6 * 0.5  # the explicit bound: dt D <= safety / 2
    assert abs(e1 - e0) / e0 < 1e-2


def test_the_scenes_two_linear_viscosities_reach_the_model():
    # The bonds' c_l and eq 5's (where bodies meet), as [numerics] names them, each with its
    # own default (0.05 and 0.25).
    comm = MPI.COMM_WORLD
    d = set_up(comm, parse_scene(plate_scene())).model.dissipation
    assert (d.linear, d.linear_contact) == (0.05, 0.25)
    d = set_up(comm, parse_scene(plate_scene(viscosity_linear=0.07))).model.dissipation
    assert (d.linear, d.linear_contact) == (0.07, 0.25)
    d = set_up(comm, parse_scene(plate_scene(viscosity_linear=0.07,
                                             viscosity_linear_contact=0.4))).model.dissipation
    assert (d.linear, d.linear_contact) == (0.07, 0.4)
