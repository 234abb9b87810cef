"""The element half inside the model: energy through plastic flow and failure, spall threshold.

Runs serially and under mpirun (element forces on ghost corners go through the reverse
scatter; the FD gradient test in tests/unit/model/test_particle_model.py covers them with
elements active).
"""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import set_up
from tests.conftest import plate_scene


def energy_after(sim, t_end):
    integ = sim.integrator
    integ.evaluate()
    e0 = sum(sim.model.energies(integ.state()))
    integ.run_until(t_end)
    integ.evaluate()
    return e0, sum(sim.model.energies(integ.state()))


def test_energy_kept_to_1e_3_through_plastic_flow_and_failure():
    # Given two aluminium blocks colliding at 2 km/s (peak pressure ~ 17 GPa: plastic flow, and
    # spall where the release waves meet), RK4 at CFL 0.1,
    # Then H = T + U (with dissipation in entropy) is kept to 1e-3 while elements yield and
    # fail (measured 4.4e-5 on one rank).
    comm = MPI.COMM_WORLD
    doc = plate_scene(scheme="4", cfl=0.1)
    doc["bodies"][1]["velocity"]["speed"] = "2 km/s"
    sim = set_up(comm, parse_scene(doc))
    e0, e1 = energy_after(sim, 1.0)
    totals = sim.model.elements.totals()
    assert totals["plastic_work"] > 0 and totals["failed_elements"] > 0
    assert abs(e1 - e0) / e0 < 1e-3


def thin_flyer_scene(speed):
    """A 2 mm flyer on the 4 mm plate: the releases meet inside the plate (a spall plane)."""
    doc = plate_scene()
    flyer = doc["bodies"][1]
    flyer["thickness"] = 0.2
    flyer["center"] = [0, 0, 0.2 + 0.095 + 0.1]  # 0.095 cm gap: just beyond the kernel reach
    flyer["velocity"]["speed"] = speed
    return doc


def spall_run(speed):
    sim = set_up(MPI.COMM_WORLD, parse_scene(thin_flyer_scene(speed)))
    v = float(sim.scene.bodies[1].velocity.speed)
    sim.integrator.run_until(0.095 / v + 1.5)
    p_max = MPI.COMM_WORLD.allreduce(sim.model.elements.max_tension, op=MPI.MAX)
    return sim.model.elements.totals(), p_max


@pytest.mark.parametrize("speed", ["100 m/s", "1 km/s"])
def test_elements_fail_exactly_where_tension_passed_the_spall_stress(speed):
    # Given a thin flyer on a plate, When the reflected release puts the pyramids in tension,
    # Then elements fail if and only if their tensile pressure passed aluminium's spall stress
    # (1.2 GPa, Appendix B): not at 100 m/s (tension reaches ~0.26 GPa), yes at 1 km/s.
    # A free flyer's contact (eq 5) is softer than the bulk and stretches the pulse, so the
    # tension is well below rho0 Us V/2 here (docs/elements.md); the analytic threshold is
    # tested without a contact in tests/regression/test_spall.py.
    totals, p_max = spall_run(speed)
    spall = 0.012
    assert (totals["failed_elements"] > 0) == (p_max > spall)
    assert (p_max > spall) == (speed == "1 km/s")


def test_failed_elements_release_their_energy_to_entropy():
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    doc["bodies"][1]["velocity"]["speed"] = "2 km/s"
    sim = set_up(comm, parse_scene(doc))
    sim.integrator.run_until(1.0)
    totals = sim.model.elements.totals()
    terms = sim.model.elements
    # Failed elements are dropped once they are an eighth of those carried, and nothing
    # was lost: the intact ones carried are the elements less the failed ones.
    assert totals["failed_elements"] > 0 and totals["damage_energy"] > 0
    assert comm.allreduce(terms.num_dropped) > 0
    carried_failed = terms.size_local - int(np.count_nonzero(terms.state.active))
    assert carried_failed < terms.DROP_FRACTION * terms.size_local
    intact = comm.allreduce(int(np.count_nonzero(terms.state.active)))
    assert intact == totals["elements"] - totals["failed_elements"]
    # Every failure is counted once, by body and cause (the count of the failed elements
    # above comes from the element state, not from these counters).
    counts = np.array(totals["failed_by_cause"])
    assert counts.shape == (2, 3) and counts.sum() == totals["failed_elements"]


@pytest.mark.parametrize("law", ["steps", "rate", "limit"])
def test_each_material_uses_its_own_damage_law_and_only_that_one_is_evaluated(law):
    # (Equal plates would not do: their releases meet at the contact, which has no strength,
    # so the elements' tension there is a numerical accident; a thin flyer spalls the plate.)
    comm = MPI.COMM_WORLD
    doc = thin_flyer_scene("1 km/s")
    doc["materials"] = {"al": {"base": "aluminium", "damage_law": law, "damage_steps": 5}}
    for body in doc["bodies"]:
        body["material"] = "al"
    sim = set_up(comm, parse_scene(doc))
    assert {x.value for x in sim.model.elements.laws} == {law}
    assert any(f"normal damage: {law}" in t for t in sim.active_terms())
    sim.integrator.run_until(0.095 / 0.1 + 1.5)  # the gap closes at 1 km/s, then release
    state = sim.model.elements.state
    assert np.all((state.D >= 0) & (state.D <= 1))
    # 1 km/s passes the spall stress under every law: elements are damaged or failed (dropped)
    damaged = comm.allreduce(int(np.count_nonzero(state.D > 0)))
    assert damaged + sim.model.elements.totals()["failed_elements"] > 0


def test_bad_damage_law_is_a_scene_error():
    from hybrid_fx.scene import SceneError

    doc = plate_scene()
    doc["materials"] = {"al": {"base": "aluminium", "damage_law": "sometimes"}}
    with pytest.raises(SceneError, match="materials.al.damage_law"):
        parse_scene(doc)


def tuler_butcher_scene(**constants):
    doc = plate_scene()
    doc["materials"] = {"al": {"base": "aluminium", "damage_law": "tuler_butcher",
                               "tuler_butcher": constants}}
    for body in doc["bodies"]:
        body["material"] = "al"
    return doc


def updates_to_first_failure(sim, x, dt, limit):
    """Inelastic updates at fixed positions x until some element fails; their number."""
    terms = sim.model.elements
    theta = np.full(len(x), 0.298)  # room temperature: no melting
    for n in range(1, limit + 1):
        terms.inelastic_update(x, theta, dt)
        if terms.totals()["failed_elements"]:
            return n, terms
    return None, terms


@pytest.mark.parametrize("dt", [0.01, 0.02])
def test_tuler_butcher_elements_fail_after_k_over_the_excess_to_the_lambda(dt):
    # Given every element stretched to J = 1.03 and held there (P = K (J - 1) = 0.0235 Mbar,
    # the same in every pyramid), sigma0 = 1 GPa, lambda = 2 and K chosen so that the
    # tension fails an element after t_f = K / (P - sigma0)^2 = 0.505 us,
    # Then all elements fail together, by tension, at the first update past t_f whatever the
    # step (51 of 0.01 us, 26 of 0.02 us), not earlier; and a restart from the checkpoint
    # of the state halfway takes the same number of updates in all.
    comm = MPI.COMM_WORLD
    kappa = 0.7832  # aluminium bulk modulus [Mbar], Appendix B
    excess = kappa * 0.03 - 0.01
    doc = tuler_butcher_scene(threshold="1 GPa", exponent=2.0, impulse=0.505 * excess**2)
    sim = set_up(comm, parse_scene(doc))
    assert any("normal damage: tuler_butcher" in t for t in sim.active_terms())
    x = np.ascontiguousarray(sim.integrator.state()[:, :3]) * 1.03 ** (1.0 / 3.0)
    n, terms = updates_to_first_failure(sim, x, dt, 100)
    assert n == int(np.ceil(0.505 / dt))
    totals = terms.totals()
    assert totals["failed_elements"] == totals["elements"]
    assert np.array(totals["failed_by_cause"])[:, 1].sum() == totals["elements"]  # tensile
    # Halfway, from a checkpoint, in a fresh set-up.
    half = set_up(comm, parse_scene(doc))
    n_half, _ = updates_to_first_failure(half, x, dt, n // 2)
    assert n_half is None
    key, state = half.model.elements.checkpoint()
    key = np.concatenate(comm.allgather(key))
    state = {k: np.concatenate(comm.allgather(v)) for k, v in state.items()}
    order = np.argsort(key)
    assert np.all(state["tension_integral"] > 0.45)
    resumed = set_up(comm, parse_scene(doc))
    resumed.model.elements.restore(key[order], {k: v[order] for k, v in state.items()},
                                   plastic_work=0.0, damage_energy=0.0, max_tension=0.0)
    n_rest, _ = updates_to_first_failure(resumed, x, dt, 100)
    assert n_rest is not None and n // 2 + n_rest == n


def test_tuler_butcher_needs_its_constants():
    from hybrid_fx.scene import SceneError

    doc = plate_scene()
    doc["materials"] = {"al": {"base": "aluminium", "damage_law": "tuler_butcher"}}
    with pytest.raises(SceneError, match=r"materials\.al\.damage_law.*tuler_butcher\]"):
        parse_scene(doc)
    for constants, field in (({"threshold": "1 GPa", "exponent": 2}, "tuler_butcher"),
                             ({"threshold": "1 GPa", "exponent": 2, "impulse": 0},
                              "tuler_butcher.impulse"),
                             ({"threshold": "1 km/s", "exponent": 2, "impulse": 1e-6},
                              "tuler_butcher.threshold")):
        with pytest.raises(SceneError, match=f"materials.al.{field}"):
            parse_scene(tuler_butcher_scene(**constants))


def test_strain_rate_of_a_uniform_shear_flow():
    # Given a material with beta1 > 0 (which turns the strain-rate computation on) and every
    # particle moving with v = (gamma_dot z, 0, 0), Then each element's effective strain rate
    # is sqrt(2/3 D':D') = gamma_dot / sqrt(3) (D_xz = gamma_dot / 2). Eq 21's use of it is
    # tested in test_plasticity.py.
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    doc["materials"] = {"al": {"base": "aluminium", "strain_rate_hardening": 1e-4}}
    for body in doc["bodies"]:
        body["material"] = "al"
    sim = set_up(comm, parse_scene(doc))
    terms = sim.model.elements
    assert terms.rate_dependent
    x = sim.model.particles.x
    gamma_dot = 0.01  # 1/us
    v = np.zeros_like(x)
    v[:, 0] = gamma_dot * x[:, 2]
    rate = terms.strain_rate(x, v)
    np.testing.assert_allclose(rate, gamma_dot / np.sqrt(3), rtol=1e-10)


def test_forces_left_by_the_inelastic_update_equal_recomputed_forces():
    # Given two blocks colliding at 2 km/s, in the window where elements yield and fail,
    # When each step's inelastic update leaves the forces at the new state for the next
    # step's first evaluation (scaled by the damage, the flowing elements' shear redone),
    # Then they equal forces computed afresh from the updated state, and so does the energy.
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    doc["bodies"][1]["velocity"]["speed"] = "2 km/s"
    sim = set_up(comm, parse_scene(doc))
    integ, terms = sim.integrator, sim.model.elements
    integ.run_until(0.4)
    before = terms.totals()
    worst = 0.0
    for _ in range(30):
        integ.step()
        x = np.ascontiguousarray(integ.state()[:, :3])
        assert terms._cached is not None
        kept, kept_energy = terms.forces(x), terms.energy_local
        terms._cached = None
        fresh = terms.forces(x)
        scale = comm.allreduce(float(np.abs(fresh).max(initial=0.0)), op=MPI.MAX)
        worst = max(worst, comm.allreduce(float(np.abs(kept - fresh).max(initial=0.0)),
                                          op=MPI.MAX) / scale)
        e_kept, e_fresh = comm.allreduce(kept_energy), comm.allreduce(terms.energy_local)
        assert abs(e_kept - e_fresh) <= 1e-12 * abs(e_fresh)
    after = terms.totals()
    assert after["plastic_work"] > before["plastic_work"]
    assert after["damage_energy"] > before["damage_energy"]
    assert worst < 1e-12


def test_inelastic_update_reusing_the_evaluations_kinematics_equals_recomputing_them():
    # Given two identical kick-drift-kick runs of blocks colliding at 2 km/s (plastic flow
    # and failure), When one run's inelastic updates reuse the kinematics of the step's
    # evaluation (at the same positions) and the other's recompute them,
    # Then the two runs stay bit for bit the same through 30 steps, and the first did reuse.
    comm = MPI.COMM_WORLD
    doc = plate_scene()
    doc["bodies"][1]["velocity"]["speed"] = "2 km/s"
    reusing, recomputing = (set_up(comm, parse_scene(doc)) for _ in range(2))
    reused = []
    for sim, forget in ((reusing, False), (recomputing, True)):
        terms = sim.model.elements
        update = terms.inelastic_update

        def wrapped(*args, terms=terms, update=update, forget=forget, **kwargs):
            if forget:
                terms._evaluated = None
            else:
                reused.append(terms._evaluated is not None)
            return update(*args, **kwargs)

        terms.inelastic_update = wrapped
        sim.integrator.run_until(0.4)
    for _ in range(30):
        reusing.integrator.step()
        recomputing.integrator.step()
    assert all(reused) and len(reused) > 30
    assert np.array_equal(reusing.integrator.state(), recomputing.integrator.state())
    assert reusing.model.elements.totals() == recomputing.model.elements.totals()
    assert recomputing.model.elements.totals()["plastic_work"] > 0


def test_shear_wave_term_follows_the_intact_elements_on_every_rank():
    # Given the blocks (0.1 cm cells, corner planes at x = -0.3, -0.2, ..., 0.3), Then every
    # particle carries the shear term 4/3 mu / rho0 of its intact elements, on whichever rank
    # they are (a corner owned here may sit only in the other rank's cells). When every
    # element with its centre at x < 0 fails, Then the particles left of x = 0 carry none (a
    # free or hydrodynamic particle's wave bound is its sound speed alone), those from the
    # plane x = 0 on still do; When the rest is half damaged, their term halves with (1 - d).
    comm = MPI.COMM_WORLD
    sim = set_up(comm, parse_scene(plate_scene()))
    terms, x = sim.model.elements, sim.model.particles.x
    rho0 = sim.model.particles.rho0
    full = 4.0 / 3.0 * terms.mu[0] / rho0
    assert np.all(terms.mu == terms.mu[0])
    np.testing.assert_array_equal(terms.wave_speed_squared_shear(), full)
    centre_x = terms._ghosted(x)[terms.conn[:, 8], 0]
    st = terms.state
    st.d[centre_x < 0] = 1.0
    st.D[centre_x < 0] = 1.0
    shear = terms.wave_speed_squared_shear()
    left = x[:, 0] < -0.01
    assert comm.allreduce(int(left.sum())) > 0 and comm.allreduce(int((~left).sum())) > 0
    assert np.all(shear[left] == 0.0)
    np.testing.assert_array_equal(shear[~left], full[~left])
    st.d[centre_x >= 0] = 0.5
    np.testing.assert_allclose(terms.wave_speed_squared_shear()[~left], 0.5 * full[~left],
                               rtol=1e-15)
