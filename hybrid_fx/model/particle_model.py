"""The scene's active terms assembled into one right-hand side of Hamilton's equations.

State per owned particle, blocked by 7: position c (3) [cm], momentum p (3) [g cm/us], and
the entropy variable X = exp(s / c_v) (1) [-], a monotone function of the total entropy
S = m c_v ln X [Mbar cm3/kK]. Rates (eq 31 and 28):

    dc/dt = p / m,   dp/dt = -dU0/dc - f_visc,   dS/dt = (D - Q) / theta
    <=>  dX/dt = (D - Q) / (m c_v theta_s(rho))      (theta = theta_s X)

Why X and not S: with theta = theta_s exp(s/c_v), dS/dt = D/theta is stiff when a cold
particle is suddenly heated (first contact at 10 km/s: one explicit step raised s by 12 c_v
and the temperature by e^12); dX/dt is the same equation without the exponential.

One evaluation (collective): Verlet check -> (rebuild halo and pairs) -> halo positions and
velocities -> density (:mod:`.density`) -> EOS (:mod:`.material_state`) -> halo of m P/rho^2,
c, theta -> pair, bond and element forces -> step bounds (:mod:`.step_records`).
"""

from __future__ import annotations

import logging

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx import diagnostics, kick_viscosity
from hybrid_fx.diagnostics import NumericalBlowUp
from hybrid_fx.eos import EquationOfState
from hybrid_fx.kick_viscosity import ViscousRecord
from hybrid_fx.materials import Material
from hybrid_fx.model.density import KERNEL_BETA, ParticleDensity
from hybrid_fx.model.evaluation import Dissipation, EvaluationInputs, Fields
from hybrid_fx.model.material_state import X_MIN, MaterialState
from hybrid_fx.model.step_records import BoundInputs, ParticleStepBounds
from hybrid_fx.neighbourhood import Neighbourhood
from hybrid_fx.particles import deformation, kernels, state
from hybrid_fx.particles.lattice import ParticleSet
from hybrid_fx.scene import VISCOSITY_UPDATES
from hybrid_fx.threads import copy, zeros

log = logging.getLogger(__name__)

BLOCK = 7
class InitialContact(ValueError):
    """Bodies placed so close that they interact at t = 0 (a scene mistake)."""


class ParticleModel:
    """Right-hand side of the particle terms for one rank's owned particles.

    Args:
        comm: Communicator of the particle set.
        particles: This rank's owned particles.
        materials: Materials indexed by ``particles.material``.
        dissipation: Viscosity and conduction coefficients.
        strength: Build the element terms for materials with a shear modulus.
        density: One of :data:`DENSITY_MODELS`.
        viscosity_update: One of :data:`VISCOSITY_UPDATES`: "rates" puts the viscous
            forces and heating in the rates (an explicit term with its step bound); "kick"
            leaves them out, for the kicks to apply as a limited relaxation
            (:meth:`viscous_relaxation`).
        contact_stiffening: gamma of the stiffened eq 5 kernel [-] (0: eq 5 as printed;
            :func:`hybrid_fx.particles.kernels.contact_shape`).
        contact_surface: Where bodies meet, one of :data:`hybrid_fx.scene.CONTACT_SURFACES`
            (:mod:`hybrid_fx.particles.cell_faces`).
    """

    def __init__(self, comm: MPI.Comm, particles: ParticleSet, materials: list[Material], *,
                 dissipation: Dissipation, strength: bool = True, density: str = "affine_corrected",
                 viscosity_update: str = "rates", contact_stiffening: float = 0.0,
                 contact_surface: str = "cell_faces"):
        if viscosity_update not in VISCOSITY_UPDATES:
            raise ValueError(f"viscosity_update must be one of {VISCOSITY_UPDATES}, "
                             f"got {viscosity_update!r}")
        #: The reference density (eqs 4 and 5, and the stencil's term).
        self.density_model = ParticleDensity(density, contact_stiffening=contact_stiffening,
                                             contact_surface=contact_surface)
        self.viscosity_update = viscosity_update
        #: The first non-finite derived field seen (text for the blow-up diagnosis), or "".
        self.first_bad_field = ""
        self._last_x: npt.NDArray[np.float64] | None = None  # positions at the last evaluation
        self.comm = comm
        self.particles = particles
        self.dissipation = dissipation
        #: Each particle's EOS and specific heat.
        self.material_state = MaterialState(materials, particles.material, particles.mass)
        self.nbr = Neighbourhood(comm, particles, cv=self.cv,
                                 usable=np.zeros(particles.size_local, dtype=bool))
        self.evaluations = 0
        self.fields: Fields | None = None
        #: The last evaluation's viscous record (for exact heating in kick-drift-kick).
        self.viscous: ViscousRecord | None = None
        #: Element forces on the owned particles in the last evaluation (n, 3).
        self.element_force: npt.NDArray[np.float64] | None = None
        self._limit_radii_at_rest()
        self.elements = None
        has_strength = any(m.shear_modulus > 0 for m in materials) and strength
        if has_strength:
            from hybrid_fx.elements.terms import ElementTerms

            terms = ElementTerms(comm, particles, materials)
            if comm.allreduce(terms.size_local) > 0:
                self.elements = terms
        #: The step bounds of the evaluations (per particle, and global until taken).
        self.step_bounds = ParticleStepBounds(self.particles.h, self.particles.rho0,
                                              skin=self.nbr.skin, elements=self.elements)

    # -- the parts' state, by the names the integrators and tests read ------------------
    @property
    def eos(self) -> list[EquationOfState]:
        """Each material's EOS, in material order."""
        return self.material_state.eos

    @property
    def cv(self) -> npt.NDArray[np.float64]:
        """Specific heat of each owned particle [Mbar cm3/(g kK)]."""
        return self.material_state.cv

    # -- state layout ------------------------------------------------------------------
    @property
    def size_local(self) -> int:
        """Number of owned particles."""
        return self.particles.size_local

    @property
    def pi(self) -> npt.NDArray[np.int32]:
        """First local particle of each pair."""
        return self.nbr.pi

    @property
    def pj(self) -> npt.NDArray[np.int32]:
        """Second local particle of each pair."""
        return self.nbr.pj

    @property
    def r0(self) -> npt.NDArray[np.float64]:
        """Reference rest distance of each pair [cm] (0: contact pair; < 0: bonded pair)."""
        return self.nbr.r0

    @property
    def rebuilds(self) -> int:
        """Neighbour-list rebuilds so far."""
        return self.nbr.rebuilds

    @property
    def max_halo(self) -> int:
        """Largest number of halo particles held so far on this rank."""
        return self.nbr.max_halo

    def initial_state(self, velocity: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Blocked state (n, 7) at rest entropy, with velocities (n, 3) [cm/us]."""
        y = np.zeros((self.size_local, BLOCK))
        y[:, :3] = self.particles.x
        y[:, 3:6] = self.particles.mass[:, None] * velocity
        y[:, 6] = 1.0  # s = 0: the reference isentrope
        return y

    def entropy(self, y: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Total entropy S = m c_v ln X of each owned particle [Mbar cm3/kK] (local)."""
        return self.material_state.entropy(y[:, 6])

    def entropy_variable(self, S: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """The state's X = exp(S / (m c_v)) for total entropies S (local)."""
        return self.material_state.entropy_variable(S)

    # -- neighbour bookkeeping -----------------------------------------------------------
    def _pairs(self, xl: npt.NDArray[np.float64]) -> None:
        nb = self.nbr
        nb.build_pairs(xl)
        self.density_model.pairs_built(nb)

    def _limit_radii_at_rest(self) -> None:
        """Shrink h_p where a non-reference pair of one body sits inside the eq 5 support.

        On a distorted hex (short edges, the block-structured sphere's shell) two corners of
        one cell can be closer than 2 h_p, and eq 5 would then raise the density at rest.
        Capping h_p at half the nearest non-reference rest distance keeps rho = rho0 exactly
        in the reference configuration. Collective.
        """
        nb = self.nbr
        x = self.particles.x
        nb.update(x)
        xl = nb.local(x)
        self._pairs(xl)
        other = nb.r0 == 0.0
        pi, pj = nb.pi[other], nb.pj[other]
        r = np.linalg.norm(xl[pi] - xl[pj], axis=1)
        same = nb.body[pi] == nb.body[pj]
        h = nb.columns[2].copy()
        cap = 0.5 * r * (1.0 - 1e-6)
        np.minimum.at(h, pi[same], cap[same])
        np.minimum.at(h, pj[same], cap[same])
        n = self.size_local
        self.radii_capped = int(np.count_nonzero(h[:n] < self.particles.h))
        self.particles.h = np.ascontiguousarray(h[:n])
        # A_i = sum D D^T of each owned particle's reference bonds, all present at rest.
        self.density_model.at_rest(nb, xl, nhat=self.particles.nhat)
        nb.invalidate()  # halo copies of h are stale: rebuild at the first evaluation
        hl = nb.columns[2]
        touching = (~same) & ((r < 2 * hl[pi]) | (r < 2 * hl[pj]))
        gap = float(r[touching].min()) if touching.any() else np.inf
        gap = self.comm.allreduce(gap, op=MPI.MIN)
        if np.isfinite(gap):
            raise InitialContact(
                f"two bodies start within the contact kernel's reach (closest particles "
                f"{gap:.4g} cm apart, reach up to {nb.kernel_reach:.4g} cm): move them apart")

    # -- right-hand side -----------------------------------------------------------------
    def rates(self, t: float, y: npt.NDArray[np.float64],
              out: npt.NDArray[np.float64] | None = None) -> npt.NDArray[np.float64]:
        """d/dt of the blocked state (n, 7), written into ``out`` if given; collective on comm.

        Also records this state's step bounds (:attr:`step_bounds`).

        Raises:
            NumericalBlowUp: If a position, momentum, entropy or derived field is not finite
                (raised on every rank, from a collective check).
        """
        ev, _ = self.evaluation_inputs(t, y)
        n = self.size_local
        nl = ev.xl.shape[0]
        force = zeros((nl, 3))
        diss, heat, closing, damping, touching = (np.zeros(nl) for _ in range(5))
        visc_coef = np.empty(self.nbr.pi.shape[0])  # (every pair's is written)
        self.particle_passes(ev, force, diss, heat, closing, damping, visc_coef, touching)
        if self.elements is not None:
            self.element_force = self.elements.forces(ev.x)
            force[:n] += self.element_force
        self.record_bounds(ev, closing, damping, touching)
        self.note_fields(t, y, ev, force[:n])
        if out is None:
            out = np.empty_like(y)
        theta_s = np.empty(n)
        # With the viscosity in the kicks, the rates carry conduction only.
        heating = diss if self.viscosity_update == "rates" else np.zeros(nl)
        state.pack_rates(ev.v, force, heating, heat, self.particles.mass, self.cv, ev.theta, y,
                         X_MIN, out, theta_s)
        self.viscous = ViscousRecord(visc_coef, ev.vl, diss[:n], theta_s, damping[:n])
        return out

    def particle_passes(self, ev: EvaluationInputs, force: npt.NDArray[np.float64],
                        diss: npt.NDArray[np.float64], heat: npt.NDArray[np.float64],
                        closing: npt.NDArray[np.float64], damping: npt.NDArray[np.float64],
                        visc_coef: npt.NDArray[np.float64], touching: npt.NDArray[np.float64],
                        *, level: npt.NDArray[np.int64] | None = None, pass_level: int = -1
                        ) -> None:
        """The pair and bond force passes of an evaluation, added to the given sums; local.

        As :func:`hybrid_fx.particles.kernels.pair_forces` (every pair's terms, or with
        ``level`` those of bin ``pass_level`` only) and then the stencil's bonds
        (:func:`hybrid_fx.particles.deformation.bond_forces`), on ``ev``'s local arrays.
        """
        nb, d = self.nbr, self.dissipation
        kernels.pair_forces(nb.pi, nb.pj, nb.r0, ev.xl, ev.vl, ev.rho0_l, ev.h_l, ev.nhat_l,
                            KERNEL_BETA, ev.a_l, ev.a_ref_l, ev.mass_l, ev.c_l, ev.th_l, ev.cv_l,
                            d.linear, d.quadratic, d.conduction, nb.reach_local, force, diss,
                            heat, closing, damping, visc_coef, touching,
                            viscous_force=self.viscosity_update == "rates",
                            stiffening=self.density_model.contact_stiffening, level=level,
                            pass_level=pass_level, visc_linear_contact=d.linear_contact)
        if self.density_model.stencil is not None:
            deformation.bond_forces(self.density_model.bonds, ev.xl, nb.x0, ev.g_l, ev.q_l,
                                    ev.spring_l, ev.shift_l, force, level=level,
                                    pass_level=pass_level)

    def evaluation_inputs(self, t: float, y: npt.NDArray[np.float64],
                          extra: tuple[npt.NDArray[np.float64], ...] = ()
                          ) -> tuple[EvaluationInputs, list[npt.NDArray[np.float64]]]:
        """An evaluation's first half: checks, lists, halo, density, EOS; collective.

        ``extra`` owned columns travel to the halo with the EOS results; their local
        (owned + halo) forms are returned with the inputs.
        """
        n = self.size_local
        nb = self.nbr
        x = copy(y[:, :3])
        m = self.particles.mass
        v = np.empty((n, 3))
        state.velocities(y, m, v)
        diagnostics.check_finite(self.comm, t, y, self.particles, last_x=self._last_x,
                                 first_bad_field=self.first_bad_field)
        nb.update(x, v)
        xl, vl = nb.local_columns((x, v))
        if nb.need_pairs:
            self._pairs(xl)
        mass_l, rho0_l, h_l, nhat_l, cv_l = nb.columns
        dens = self.density_model.evaluate(nb, xl, nhat=self.particles.nhat)
        rho_o = dens.rho
        u, p, theta, c = self.material_state.evaluate(rho_o, y[:, 6])
        a = m * p / rho_o**2
        g_l = q_l = spring_l = shift_l = None
        if dens.stencil is not None:
            # The bond terms' factors a_ref, q_i, G_i, the fade's spring and the translation's
            # shift (0 where the stencil term does not count), to the halo with a, c, theta.
            a_l, c_l, th_l, a_ref_l, q_l, g_l, spring_l, shift_l, *extra_l = nb.local_columns(
                (a, c, theta, *dens.stencil.factors(a), *extra))
        else:
            a_l, c_l, th_l, *extra_l = nb.local_columns((a, c, theta, *extra))
            a_ref_l = a_l
        self.fields = Fields(rho_o, p, theta, c, u)
        return EvaluationInputs(
            x=x, v=v, travel=nb.travel_step, xl=xl, vl=vl, mass_l=mass_l, rho0_l=rho0_l,
            h_l=h_l, nhat_l=nhat_l, cv_l=cv_l, a_l=a_l, a_ref_l=a_ref_l, c_l=c_l, th_l=th_l,
            g_l=g_l, q_l=q_l, spring_l=spring_l, shift_l=shift_l, rho=rho_o, c=c, theta=theta,
            pressure=p,
            stencil_active=None if dens.stencil is None else dens.stencil.active,
            rebuilds=nb.rebuilds), list(extra_l)

    def record_bounds(self, ev: EvaluationInputs, closing: npt.NDArray[np.float64],
                      damping: npt.NDArray[np.float64], touching: npt.NDArray[np.float64]
                      ) -> None:
        """An evaluation's step bounds, per particle and global; local."""
        n = self.size_local
        c, rho_o = ev.c, ev.rho
        if ev.stencil_active is not None:
            # The stencil term can carry force with every bond stretched (a lateral
            # stretch), whether or not a pair is compressed.
            touching[:n] = np.maximum(touching[:n], ev.stencil_active)
        self.step_bounds.record(BoundInputs(closing[:n], damping[:n], touching[:n], rho_o, c,
                                            ev.v), travel=ev.travel)
        self._last_x = ev.x
        self.evaluations += 1

    def note_fields(self, t: float, y: npt.NDArray[np.float64], ev: EvaluationInputs,
                    force: npt.NDArray[np.float64]) -> None:
        """Keep the first non-finite derived field for the blow-up diagnosis; local.

        Only until one is found (:attr:`first_bad_field`): callers whose ``force`` costs
        something to assemble may skip the call once it is set.
        """
        if not self.first_bad_field:
            self.first_bad_field = diagnostics.first_bad_field(
                t, y, self.particles, {"density": ev.rho, "pressure": ev.pressure,
                                       "temperature": ev.theta, "sound speed": ev.c,
                                       "force": force})

    def viscous_relaxation(self, y: npt.NDArray[np.float64], duration: float
                           ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """A kick's viscous impulses and their heat as dX; collective (:mod:`.kick_viscosity`)."""
        assert self.viscous is not None, "no evaluation yet"
        return kick_viscosity.relax(self.nbr, self.particles.mass, self.cv, self.viscous, y,
                                    duration)

    def exact_viscous_heating(self, v_mid: npt.NDArray[np.float64], duration: float
                              ) -> npt.NDArray[np.float64]:
        """A kick's viscous heating made exact, as dX; collective (:mod:`.kick_viscosity`)."""
        assert self.viscous is not None, "no evaluation yet"
        return kick_viscosity.exact_heating(self.nbr, self.particles.mass, self.cv,
                                            self.viscous, v_mid, duration)

    # -- diagnostics ---------------------------------------------------------------------
    def energies(self, y: npt.NDArray[np.float64]) -> tuple[float, float]:
        """Global kinetic and internal energy [Mbar cm3] of state y; collective.

        Uses the fields of the last evaluation, which must have been at this state.
        """
        m = self.particles.mass
        kinetic = 0.5 * float(np.sum(np.sum(y[:, 3:6] ** 2, axis=1) / m))
        assert self.fields is not None
        internal = float(np.sum(m * self.fields.internal_energy))
        if self.elements is not None:
            internal += self.elements.energy_local
        return (self.comm.allreduce(kinetic, op=MPI.SUM),
                self.comm.allreduce(internal, op=MPI.SUM))

    def after_step(self, y: npt.NDArray[np.float64], dt: float, t: float = np.nan, *,
                   rates: npt.NDArray[np.float64] | None = None
                   ) -> npt.NDArray[np.float64] | None:
        """Once-per-step element updates (plastic flow, damage); the new state or None.

        The stored energy they release goes to the particles' entropy exactly:
        u(rho, s + ds) - u(rho, s) = de gives ds = c_v ln(1 + de / (c_v theta)) for the EOS
        form of :mod:`hybrid_fx.eos` (theta from the step's last evaluation). Collective.

        Args:
            y: The state at the end of the step (n, 7).
            dt: The step just taken [us].
            t: Its end time [us] (for diagnoses).
            rates: The rates of the step's last evaluation, at y's positions, kept for the
                next step (kick-drift-kick): their forces are changed in place by what the
                update changed in the element forces.

        Raises:
            NumericalBlowUp: If an element's internal state became non-finite (on every
                rank), naming the quantity, the element and the time ``t`` [us].
        """
        if self.elements is None:
            return None
        assert self.fields is not None
        released = self.elements.inelastic_update(
            copy(y[:, :3]), self.fields.temperature, dt,
            v=(y[:, 3:6] / self.particles.mass[:, None] if self.elements.rate_dependent
               else None))
        self.check_elements(t)
        if rates is not None and self.element_force is not None:
            new = self.elements.updated_forces
            state.add_force_change(rates, new, self.element_force)
            self.element_force = new
        return self.released_to_entropy(y, released)

    def check_elements(self, t: float) -> None:
        """Stop where an element's internal state is not finite; collective.

        Raises:
            NumericalBlowUp: On every rank, naming the quantity, the element and ``t`` [us].
        """
        assert self.elements is not None
        bad = self.comm.allreduce(self.elements.first_non_finite(), op=MPI.MAX)
        if bad:
            raise NumericalBlowUp(f"non-finite {bad} at t = {t:.6g} us")

    def released_to_entropy(self, y: npt.NDArray[np.float64],
                            released: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """State y with each particle's released element energy [Mbar cm3] in its X; local.

        X' = X (1 + de / (c_v theta)), the exact credit (:meth:`after_step`), theta from the
        last evaluation.
        """
        assert self.fields is not None
        out = copy(y)
        out[:, 6] *= 1.0 + released / (self.particles.mass * self.cv * self.fields.temperature)
        return out

    def extremes(self, y: npt.NDArray[np.float64]) -> str:
        """The fastest and the hottest particle of state y, as text; collective.

        Uses the temperatures of the last evaluation, which must have been at this state.
        """
        assert self.fields is not None
        return diagnostics.extremes(self.comm, y, self.particles, self.fields.temperature)

    def momentum(self, y: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Global linear momentum [g cm/us]; collective."""
        return np.asarray(self.comm.allreduce(y[:, 3:6].sum(axis=0), op=MPI.SUM))
