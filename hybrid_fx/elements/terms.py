"""The element half of the hybrid method on DOLFINx/PETSc data: forces and inelastic updates.

Each owned hex of a strength material carries shear (eq 12, :mod:`.hexahedron`) and its six
pyramids hydrostatic tension (eq 11, :mod:`.pyramid`). Corner particles may be ghosts (owned
by another rank): their positions come by a forward ghost update of a ghosted PETSc vector on
the particle index map, and the element forces on them go back to their owners by a reverse
scatter-add. Element internal state (plastic strain, damage, historical maxima) is cell data
of the owned cells; it never moves.

Once per step, :meth:`ElementTerms.inelastic_update` applies plastic flow (eqs 16-22) and
damage (eqs 23-24, or 25/26), and credits the stored energy they release, 1/9 to each of the
element's 9 particles, to the particles' entropy (eq 29), so that H = T + U is kept.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.elements import damage as dmg
from hybrid_fx.elements import incidence
from hybrid_fx.elements.hexahedron import reference_gradients, shear_kernel
from hybrid_fx.elements.plasticity import (
    effective_plastic_strain_increment,
    effective_stress,
    plastic_increment,
    yield_stress,
)
from hybrid_fx.elements.pyramid import (
    mean_tensile_pressure,
    reference_pyramid_volumes,
    tension_kernel,
)
from hybrid_fx.geometry.mesh import hex_volumes
from hybrid_fx.materials import DamageLaw, Material, TulerButcher
from hybrid_fx.particles import state
from hybrid_fx.particles.lattice import ParticleSet
from hybrid_fx.threads import copy, zeros


def _steps(*, history_max, threshold, n_f, damage, weight=1.0):
    """Eq 23-24 fixed-steps increment with a per-element n_f (rounded to whole steps).

    ``weight`` is the number of the run's finest steps the update stands for (an element
    in step bin k is updated once every 2^k of them, :mod:`hybrid_fx.step_bins`): the law
    counts finest steps, so an element fails as many finest steps after meeting its
    criterion whatever its bin.
    """
    met = np.asarray(history_max) > np.asarray(threshold)
    return np.minimum(np.where(met, weight / np.maximum(np.round(n_f), 1.0), 0.0),
                      1.0 - np.clip(damage, 0.0, 1.0))


@dataclass
class ElementState:
    """Internal state of the owned strength elements (cell data, one row per element).

    Attributes:
        d: Deviatoric damage [-].
        D: Normal damage [-].
        Ep: Plastic strain tensor [-], (n, 3, 3).
        eps_p: Effective plastic strain [-].
        theta_h: Maximum historical homologous temperature [-].
        sigma_max: Maximum historical principal stress of eq 19's S [Mbar].
        p_max: Maximum historical tensile pressure [Mbar].
        tension_integral: Tuler-Butcher damage integral so far, as a fraction of its K [-]
            (0 for the other laws); the element fails by tension when it reaches 1.
    """

    d: npt.NDArray[np.float64]
    D: npt.NDArray[np.float64]
    Ep: npt.NDArray[np.float64]
    eps_p: npt.NDArray[np.float64]
    theta_h: npt.NDArray[np.float64]
    sigma_max: npt.NDArray[np.float64]
    p_max: npt.NDArray[np.float64]
    tension_integral: npt.NDArray[np.float64]

    @classmethod
    def intact(cls, n: int) -> ElementState:
        """Undamaged, unstrained elements."""
        z = np.zeros(n)
        return cls(z.copy(), z.copy(), np.zeros((n, 3, 3)), z.copy(), z.copy(), z.copy(),
                   z.copy(), z.copy())

    @property
    def active(self) -> npt.NDArray[np.bool_]:
        """Elements that still carry force (not failed)."""
        return (self.d < 1.0) & (self.D < 1.0)


class ElementTerms:
    """Element forces and inelastic updates for one rank's owned strength cells.

    Args:
        comm: Communicator of the particle set.
        particles: Owned particles, with their cell connectivity.
        materials: Materials by index; cells whose material has no shear modulus get no
            element (a hydrodynamic material builds no element terms).
    """

    def __init__(self, comm: MPI.Comm, particles: ParticleSet, materials: list[Material]):
        from dolfinx.la.petsc import create_vector

        self.comm = comm
        self.particles = particles
        cell_mat = particles.material[particles.cell_particles[:, 8]]
        strong = np.array([m.shear_modulus > 0 for m in materials])[cell_mat]
        self.cells = np.flatnonzero(strong)
        self.conn = particles.cell_particles[self.cells]  # (n, 9): 8 corners, centre
        mats = cell_mat[self.cells]
        col = {f: np.array([getattr(m, f) for m in materials])[mats] for f in (
            "shear_modulus", "bulk_modulus", "yield_initial", "yield_max", "hardening_modulus",
            "hardening_exponent", "thermal_softening", "spall_stress", "failure_strain",
            "melt_temperature", "damage_steps", "strain_rate_hardening")}
        self.rate_dependent = bool(comm.allreduce(
            int(np.any(col["strain_rate_hardening"] > 0)), op=MPI.MAX))
        self.law = np.array([list(DamageLaw).index(m.damage_law) for m in materials])[mats]
        #: Normal-damage laws some element uses (on any rank): only those are evaluated.
        used = set(comm.allreduce([int(k) for k in np.unique(self.law)]))
        self.laws = {list(DamageLaw)[k] for k in sorted(used)}
        self.h = particles.h[self.conn[:, 8]]
        self.mu = col["shear_modulus"]
        self.kappa = col["bulk_modulus"]
        # Tuler-Butcher constants per element (inert values where the law is not used).
        tb = [m.tuler_butcher or TulerButcher(0.0, 0.0, 1.0) for m in materials]
        for name in ("threshold", "exponent", "impulse"):
            col[f"tb_{name}"] = np.array([getattr(c, name) for c in tb])[mats]
        self.props = col
        x0 = particles.cell_x0[self.cells]
        self.B = reference_gradients(x0)
        self.V0 = hex_volumes(x0)
        xc0 = particles.x[self.conn[:, 8]]
        self.V0p = reference_pyramid_volumes(x0, xc0)
        self.state = ElementState.intact(self.cells.size)
        #: Each element's step bin: the finest of its 9 particles' (:meth:`set_levels`).
        self.level = np.zeros(self.cells.size, dtype=np.int64)
        #: The new forces of the updated elements of each bin, after an inelastic update
        #: asked for them (``by_level``), (n, 3) each.
        self.updated_forces_by_level: list[npt.NDArray[np.float64]] = []
        self.num_built = int(self.cells.size)
        #: Largest element tensile pressure seen so far, failed elements included [Mbar].
        self.max_tension = 0.0
        self.num_dropped = 0
        self._xv = create_vector([(particles.index_map, 3)])
        self._f = create_vector([(particles.index_map, 4)])
        #: Rows of the ghosted vectors' local form: owned particles, then their ghosts.
        self._local_rows = particles.index_map.size_local + particles.index_map.num_ghosts
        self.temperature = np.full(self.cells.size, 0.298)  # element mean theta [kK]
        self.energy_local = 0.0
        #: (owned x, owned forces, energy_local) after the last inelastic update.
        self._cached: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float] | None = None
        #: (owned x, the split kinematics) of the last evaluation at positions its
        #: inelastic update may meet again (kick-drift-kick's end of step).
        self._evaluated: tuple[npt.NDArray[np.float64], tuple] | None = None
        self.plastic_work = 0.0
        self.damage_energy = 0.0
        #: This rank's failed elements by body (rows, the particles' body index) and cause
        #: (columns, :data:`hybrid_fx.elements.damage.FAILURE_CAUSES`).
        self.num_bodies = comm.allreduce(int(particles.body.max(initial=-1)) + 1, op=MPI.MAX)
        self.failure_counts = np.zeros((self.num_bodies, len(dmg.FAILURE_CAUSES)), dtype=np.int64)
        #: Counts the changes of the element state (inelastic updates, restores), the same
        #: on every rank: what depends on the state only can be kept until it moves.
        self.state_version = 0

    @property
    def size_local(self) -> int:
        """Owned strength elements carried: the intact and the failed not yet dropped."""
        return int(self.cells.size)

    #: Failed elements are dropped once they are this fraction of the carried ones: each
    #: drop copies every per-element array, which cost 5% of a step when done every step.
    DROP_FRACTION = 0.125

    def _drop_failed(self, *, now: bool = False) -> None:
        """Forget the failed elements: fully failed regions then cost no element work.

        A failed element never carries force again and is not written (the output shows
        intact material), so its rows leave every per-element array once enough have failed
        (``now``: whatever their number); local.
        """
        keep = self.state.active
        failed = keep.size - int(np.count_nonzero(keep))
        if failed == 0 or (not now and failed < self.DROP_FRACTION * keep.size):
            return
        self.num_dropped += failed
        for name in ("cells", "conn", "B", "V0", "V0p", "mu", "kappa", "law", "h",
                     "temperature", "level"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        self.props = {k: v[keep] for k, v in self.props.items()}
        st = self.state
        self.state = ElementState(*(np.ascontiguousarray(getattr(st, f.name)[keep])
                                    for f in fields(ElementState)))
        self.__dict__.pop("_buf", None)

    # -- communication ------------------------------------------------------------------
    def _ghosted(self, owned: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Owned rows (n, 3) plus ghost rows after a forward ghost update; collective."""
        from petsc4py import PETSc

        self._xv.getArray()[:] = owned.ravel()
        self._xv.ghostUpdate(addv=PETSc.InsertMode.INSERT,  # type: ignore[arg-type]
                            mode=PETSc.ScatterMode.FORWARD)  # type: ignore[arg-type]
        with self._xv.localForm() as loc:
            return copy(loc.getArray(readonly=True).reshape(-1, 3))

    def _reverse_add(self, local: npt.NDArray[np.float64], *, largest: bool = False
                     ) -> npt.NDArray[np.float64]:
        """Sum owned + ghost rows (m, 4) onto owners; returns owned rows (n, 4); collective.

        ``largest``: keep the largest of the owner's and the ghosts' values instead of their sum.
        """
        from petsc4py import PETSc

        with self._f.localForm() as loc:
            loc.getArray()[:] = local.ravel()
        mode = PETSc.InsertMode.MAX if largest else PETSc.InsertMode.ADD
        self._f.ghostUpdate(addv=mode,  # type: ignore[arg-type]
                           mode=PETSc.ScatterMode.REVERSE)  # type: ignore[arg-type]
        return copy(self._f.getArray(readonly=True).reshape(-1, 4))

    # -- forces -------------------------------------------------------------------------
    def _kinematics(self, xg: npt.NDArray[np.float64],
                    mask: npt.NDArray[np.bool_] | None = None):
        """Per element: tension and shear energies, corner and centre forces, S, J.

        Returns (e1, e2, f_shear, f_tension, fcentre, S, J), the corner forces of shear and
        of tension apart (damage scales them apart), zero for the elements outside ``mask``
        (None: every intact one). Calls the compiled kernels directly on buffers kept
        between calls (this is the hot path).
        """
        n = self.size_local
        if not hasattr(self, "_buf"):
            self._buf = {"x": np.empty((n, 8, 3)), "xc": np.empty((n, 3))}
        x, xc = self._buf["x"], self._buf["xc"]
        incidence.gather_corners(np.ascontiguousarray(xg), self.conn, x, xc)
        st = self.state
        active = st.active if mask is None else st.active & mask
        e2, f, S, F = zeros(n), zeros((n, 8, 3)), zeros((n, 3, 3)), zeros((n, 3, 3))
        shear_kernel(x, self.B, self.V0, self.mu, st.d, st.Ep, active, e2, f, S, F)
        e1, fc, J = zeros(n), zeros((n, 3)), zeros((n, 6))
        ft = zeros((n, 8, 3))
        tension_kernel(x, xc, self.V0p, self.kappa, st.D, active, e1, ft, fc, J)
        return e1, e2, f, ft, fc, S, J

    def forces(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Element forces -d(U1 + U2)/dc on the owned particles (n, 3); collective.

        Also sets :attr:`energy_local`, this rank's element stored energy [Mbar cm3]. At the
        positions of the last inelastic update (every step's first evaluation) the forces
        that update left are returned without recomputing them; the ranks agree on that.
        """
        if self._same_positions(x, self._cached):
            assert self._cached is not None
            self.energy_local = self._cached[2]
            return copy(self._cached[1])
        xg = self._ghosted(x)
        kin = self._kinematics(xg)
        e1, e2, f_shear, f_tension, fcentre, _, _ = kin
        # Kept for the inelastic update, which in kick-drift-kick comes at these positions.
        self._evaluated = (copy(x), kin)
        self.energy_local = float(e1.sum() + e2.sum())
        local = zeros((self._local_rows, 4))
        ones = np.ones(self.size_local)
        incidence.scatter_scaled(self.conn, f_shear, f_tension, fcentre, ones, ones,
                                 np.empty(0), local)
        return self._reverse_add(local)[:, :3]

    def set_levels(self, particle_level: npt.NDArray[np.int64]) -> None:
        """Each element's step bin: the finest of its particles' bins; collective.

        Args:
            particle_level: The owned particles' step bins (:mod:`hybrid_fx.step_bins`).
        """
        lev = np.repeat(np.asarray(particle_level, dtype=np.float64)[:, None], 3, axis=1)
        self.level = self._ghosted(lev)[:, 0][self.conn].min(axis=1).astype(np.int64)

    def forces_by_level(self, x: npt.NDArray[np.float64], top: int,
                        occupied: npt.NDArray[np.bool_] | None = None
                        ) -> list[npt.NDArray[np.float64]]:
        """The forces of the elements in each step bin 0..top on the owned particles; collective.

        Element forces -d(U1 + U2)/dc (n, 3) per bin (:attr:`level`); the elements of the
        bins above ``top`` are not computed, nor those of the bins ``occupied`` marks empty
        on every rank (zeros). Sets :attr:`energy_local` to the computed elements' stored
        energy (every element's when ``top`` is the largest bin).
        """
        xg = self._ghosted(x)
        mask = self.level <= top
        kin = self._kinematics(xg, mask)
        e1, e2, f_shear, f_tension, fcentre, _, _ = kin
        self._evaluated = (copy(x), kin)
        self.energy_local = float(e1.sum() + e2.sum())
        ones = np.ones(self.size_local)
        return [self._scatter_level(f_shear, f_tension, fcentre, ones, ones, level, occupied)
                for level in range(top + 1)]

    def _scatter_level(self, f_shear, f_tension, fcentre, keep2, keep1, level: int,
                       occupied: npt.NDArray[np.bool_] | None) -> npt.NDArray[np.float64]:
        """Scaled forces of the elements of one step bin on the owned particles; collective."""
        if occupied is not None and not occupied[level]:
            return np.zeros((self.particles.size_local, 3))
        local = zeros((self._local_rows, 4))
        sel = np.flatnonzero(self.level == level)
        if sel.size == self.size_local:  # (all of them: no copies)
            incidence.scatter_scaled(self.conn, f_shear, f_tension, fcentre, keep2, keep1,
                                     np.empty(0), local)
        elif sel.size:
            incidence.scatter_scaled(self.conn[sel], f_shear[sel], f_tension[sel],
                                     fcentre[sel], keep2[sel], keep1[sel], np.empty(0), local)
        return np.ascontiguousarray(self._reverse_add(local)[:, :3])

    def _same_positions(self, x: npt.NDArray[np.float64], kept: tuple | None) -> bool:
        """Whether ``kept`` (a cache keyed by owned positions) is at ``x`` on every rank."""
        hit = kept is not None and state.same_values(x, kept[0])
        if self.comm.size > 1:  # a rank at rest could match alone: decide together
            hit = bool(self.comm.allreduce(int(hit), op=MPI.MIN))
        return hit

    @property
    def updated_forces(self) -> npt.NDArray[np.float64]:
        """Owned element forces (n, 3) the last inelastic update left; local.

        They are the forces at that update's positions with its new plastic strain and
        damage.
        """
        assert self._cached is not None, "no inelastic update yet"
        return self._cached[1]

    # -- once per step ------------------------------------------------------------------
    def strain_rate(self, x: npt.NDArray[np.float64], v: npt.NDArray[np.float64]
                    ) -> npt.NDArray[np.float64]:
        """Effective strain rate sqrt(2/3 D':D') per element [1/us] (0 if failed); collective.

        D is the symmetric part of the velocity gradient L = (sum_k v_k (x) B_k) F^-1 at the
        centroid, D' its deviator.
        """
        xg, vg = self._ghosted(x), self._ghosted(v)
        intact = self.state.active  # a failed element's F may be singular: rate 0
        conn = self.conn[intact, :8]
        f = np.einsum("eki,ekj->eij", xg[conn], self.B[intact])
        fdot = np.einsum("eki,ekj->eij", vg[conn], self.B[intact])
        L = fdot @ np.linalg.inv(f)
        D = 0.5 * (L + np.swapaxes(L, 1, 2))
        dev = D - np.trace(D, axis1=1, axis2=2)[:, None, None] * np.eye(3) / 3.0
        rate = np.zeros(self.size_local)
        rate[intact] = np.sqrt(2.0 / 3.0 * np.einsum("eij,eij->e", dev, dev))
        return rate

    def first_non_finite(self) -> str:
        """The first owned element with a non-finite internal state, as text ("" if none).

        Names the quantity and the element by its centre particle's key (rank-independent);
        local.
        """
        st = self.state
        arrays = (st.Ep, st.eps_p, st.d, st.D, st.sigma_max, st.p_max, st.tension_integral)
        if np.isfinite(sum(float(a.sum()) for a in arrays)):
            return ""  # the per-step common case: one sum per array, no search
        for name, values in (("plastic strain", st.Ep.reshape(len(st.eps_p), 9)),
                             ("effective plastic strain", st.eps_p[:, None]),
                             ("deviatoric damage", st.d[:, None]),
                             ("normal damage", st.D[:, None]),
                             ("peak principal stress", st.sigma_max[:, None]),
                             ("peak tensile pressure", st.p_max[:, None]),
                             ("tension integral", st.tension_integral[:, None])):
            bad = ~np.all(np.isfinite(values), axis=1)
            if bad.any():
                e = int(np.argmax(bad))
                return (f"{name} of the element with centre particle "
                        f"{int(self.particles.key[self.conn[e, 8]])}")
        return ""

    def inelastic_update(self, x: npt.NDArray[np.float64], theta: npt.NDArray[np.float64],
                         dt: float | npt.NDArray[np.float64],
                         v: npt.NDArray[np.float64] | None = None, *,
                         due: npt.NDArray[np.bool_] | None = None,
                         step_weight: float | npt.NDArray[np.float64] = 1.0,
                         by_level: int | None = None,
                         occupied: npt.NDArray[np.bool_] | None = None
                         ) -> npt.NDArray[np.float64]:
        """Plastic flow and damage at positions ``x``; the energy released per owned particle.

        Returns [Mbar cm3] per owned particle: 1/9 of each element's release to each of its
        particles. Collective. ``theta`` are the owned particles' temperatures [kK] (for
        melting and thermal softening: each element takes the mean of its 9 particles);
        ``dt`` is the step just taken [us] (for the rate law, eq 25), or each element's;
        ``v`` the owned particles' velocities [cm/us], needed only by a rate-dependent
        yield stress.

        With step bins (:mod:`hybrid_fx.step_bins`) only the elements ``due`` (None: all)
        are updated, each for its own ``dt`` and standing for ``step_weight`` finest steps
        (the fixed-steps law's count); ``by_level`` = k also keeps the new forces of bins
        0..k apart (:attr:`updated_forces_by_level`; zeros for the bins ``occupied`` marks
        empty).
        """
        st, p = self.state, self.props
        every = due is None
        due_ = np.ones(self.size_local, dtype=bool) if due is None else due
        if self._same_positions(x, self._evaluated):
            # The step's evaluation was here, with this element state: its kinematics hold
            # (and its corner buffer, which the flow's shear recomputation below reads).
            assert self._evaluated is not None
            kin = self._evaluated[1]
        else:
            kin = self._kinematics(self._ghosted(x))
        self._evaluated = None  # the state changes below
        thg = self._ghosted(np.repeat(theta[:, None], 3, axis=1))[:, 0]
        e1, e2_before, f_shear, f_tension, fcentre, S, J = kin
        theta_e = np.empty(self.size_local)
        incidence.element_means(self.conn, copy(thg), theta_e)
        self.temperature = theta_e
        homologous = np.maximum(st.theta_h, np.clip(theta_e / p["melt_temperature"], 0, 1))
        st.theta_h = homologous if every else np.where(due_, homologous, st.theta_h)
        rate = (self.strain_rate(x, v) if self.rate_dependent and v is not None
                else np.zeros(self.size_local))
        y = yield_stress(eps_p=st.eps_p, strain_rate=rate, theta_h=st.theta_h, d=st.d,
                         Y0=p["yield_initial"], Ymax=p["yield_max"],
                         beta0=p["hardening_modulus"], n=p["hardening_exponent"],
                         beta1=p["strain_rate_hardening"], beta2=p["thermal_softening"])
        active = st.active if every else st.active & due_
        # Only yielding elements flow; only they need the flow rule and a new shear energy.
        yielding = active & (effective_stress(S) > y)
        flowing = np.flatnonzero(yielding)
        e2 = e2_before.copy()
        if flowing.size:
            dep, _ = plastic_increment(S=S[flowing], Ep=st.Ep[flowing], Y=y[flowing],
                                       mu=self.mu[flowing], d=st.d[flowing])
            st.Ep[flowing] += dep
            st.eps_p[flowing] += effective_plastic_strain_increment(dep)
            # The shear kernel with the yielding mask rewrites just their rows, from the
            # corners _kinematics gathered.
            shear_kernel(self._buf["x"], self.B, self.V0, self.mu, st.d, st.Ep, yielding, e2,
                         f_shear, S, np.empty((self.size_local, 3, 3)))
        # The largest eigenvalue of S is at most its Frobenius norm sqrt(2) tau: elements
        # below the spall stress by that bound cannot pass the criterion this step.
        near_mask = np.sqrt(2.0) * effective_stress(S) > p["spall_stress"]
        near = np.flatnonzero(near_mask if every else near_mask & due_)
        if near.size:
            st.sigma_max[near] = np.maximum(st.sigma_max[near], dmg.max_principal(S[near]))
        tens = mean_tensile_pressure(J=J, V0p=self.V0p, kappa=self.kappa, D=st.D)
        if not every:
            tens = np.where(due_, tens, 0.0)
        st.p_max = np.maximum(st.p_max, tens)
        self.max_tension = max(self.max_tension, float(tens.max(initial=0.0)))
        n_f = p["damage_steps"]
        w = step_weight
        dd = np.maximum(
            _steps(history_max=st.sigma_max, threshold=p["spall_stress"], n_f=n_f, damage=st.d,
                   weight=w),
            _steps(history_max=st.eps_p, threshold=p["failure_strain"], n_f=n_f, damage=st.d,
                   weight=w))
        dD = np.zeros_like(st.D)
        for law in self.laws:
            sel = self.law == list(DamageLaw).index(law)
            if law is DamageLaw.STEPS:
                inc = _steps(history_max=st.p_max, threshold=p["spall_stress"], n_f=n_f,
                             damage=st.D, weight=w)
            elif law is DamageLaw.RATE:
                c_s = np.sqrt(self.kappa / self.particles.rho0[self.conn[:, 8]])
                inc = dmg.rate_form_increment(P=tens, Pc=p["spall_stress"], c_s=c_s, h=self.h,
                                              dt=dt, D=st.D)
            elif law is DamageLaw.TULER_BUTCHER:
                # D stays 0 (the element keeps its full tension) until the integral is
                # reached, then the element fails at once, as in Tuler & Butcher.
                grow = dmg.tuler_butcher_increment(
                    P=tens[sel], threshold=p["tb_threshold"][sel],
                    exponent=p["tb_exponent"][sel], impulse=p["tb_impulse"][sel],
                    dt=dt if np.ndim(dt) == 0 else np.asarray(dt)[sel])
                st.tension_integral[sel] += grow if every else grow * due_[sel]
                inc = np.where(st.tension_integral >= 1.0, 1.0 - st.D, 0.0)
            else:
                inc = dmg.limiting_increment(P=tens, Pc=p["spall_stress"], D=st.D)
            dD[sel] = inc[sel]
        melted = theta_e >= p["melt_temperature"]
        if not every:
            melted &= due_
        d_old, D_old = st.d, st.D
        st.d = np.where(melted, 1.0, st.d + dd * active)
        st.D = np.where(melted, 1.0, st.D + dD * active)
        cause = dmg.failure_causes(was_intact=active, melted=melted, d=st.d, D=st.D)
        hit = cause >= 0
        if hit.any():
            np.add.at(self.failure_counts, (self.particles.body[self.conn[hit, 8]], cause[hit]), 1)
        failed = ~st.active
        st.d[failed] = 1.0  # a failed element loses shear and tension together
        st.D[failed] = 1.0
        # U2 is proportional to (1 - d) and U1 to (1 - D) at fixed positions and Ep.
        with np.errstate(divide="ignore", invalid="ignore"):
            keep2 = np.where(d_old < 1.0, (1.0 - st.d) / (1.0 - d_old), 0.0)
            keep1 = np.where(D_old < 1.0, (1.0 - st.D) / (1.0 - D_old), 0.0)
        released_plastic = np.maximum(e2_before - e2, 0.0)
        released_damage = (1.0 - keep2) * e2 + (1.0 - keep1) * e1
        self.plastic_work += float(released_plastic.sum())
        self.damage_energy += float(released_damage.sum())
        share = (released_plastic + released_damage) / 9.0
        # The forces at x with the new state, for the next step's first evaluation: U2 and
        # U1 scale by keep2 and keep1, and the flowing elements' shear was recomputed.
        local = zeros((self._local_rows, 4))
        incidence.scatter_scaled(self.conn, f_shear, f_tension, fcentre, keep2, keep1,
                                 share, local)
        summed = self._reverse_add(local)
        self._cached = (copy(x), copy(summed[:, :3]),
                        float((keep2 * e2).sum() + (keep1 * e1).sum()))
        if by_level is not None:
            self.updated_forces_by_level = [
                self._scatter_level(f_shear, f_tension, fcentre, keep2, keep1, level, occupied)
                for level in range(by_level + 1)]
        self._drop_failed()
        self.state_version += 1
        return copy(summed[:, 3])

    def checkpoint(self) -> tuple[npt.NDArray[np.int64], dict[str, npt.NDArray[np.float64]]]:
        """Centre-particle keys and internal state of the carried elements; local."""
        st, n = self.state, self.size_local
        return self.particles.key[self.conn[:, 8]], {
            "d": st.d, "D": st.D, "Ep": st.Ep.reshape(n, 9), "eps_p": st.eps_p,
            "theta_h": st.theta_h, "sigma_max": st.sigma_max, "p_max": st.p_max,
            "tension_integral": st.tension_integral, "temperature": self.temperature}

    def restore(self, key: npt.NDArray[np.int64], state: dict[str, npt.NDArray[np.float64]],
                *, plastic_work: float, damage_energy: float, max_tension: float,
                failure_counts: npt.ArrayLike | None = None) -> None:
        """Take the elements' state from a checkpoint; elements it lacks had failed; local.

        ``key`` (sorted) and ``state`` are :meth:`checkpoint`'s, gathered over all ranks.
        The energy totals and ``failure_counts`` (bodies x causes, :meth:`totals`'
        ``failed_by_cause``; None: a checkpoint written before they were kept) are global:
        pass them on one rank and zeros on the others.
        """
        mine = self.particles.key[self.conn[:, 8]]
        at = np.minimum(np.searchsorted(key, mine), max(len(key) - 1, 0))
        found = key[at] == mine if len(key) else np.zeros(mine.size, dtype=bool)
        src = at[found]
        st = self.state
        for name in ("d", "D", "eps_p", "theta_h", "sigma_max", "p_max", "tension_integral"):
            getattr(st, name)[found] = state[name][src]
        st.Ep[found] = state["Ep"][src].reshape(-1, 3, 3)
        self.temperature[found] = state["temperature"][src]
        st.d[~found] = 1.0
        st.D[~found] = 1.0
        self.plastic_work, self.damage_energy = plastic_work, damage_energy
        self.max_tension = max_tension
        self.failure_counts[:] = 0 if failure_counts is None else np.asarray(failure_counts)
        self._cached = self._evaluated = None
        self._drop_failed(now=True)
        self.state_version += 1

    def frame(self, x: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.int64], dict]:
        """Keys and output fields of the intact elements at positions x; collective.

        Returns the centre-particle keys and ``corners`` (n, 8, 3) [cm] in the current
        configuration, with d, D, effective plastic strain and mean temperature [kK].
        """
        xg = self._ghosted(x)
        keep = self.state.active
        st = self.state
        key = self.particles.key[self.conn[keep, 8]]
        return key, {"corners": xg[self.conn[keep, :8]], "d": st.d[keep], "D": st.D[keep],
                     "plastic_strain": st.eps_p[keep], "temperature": self.temperature[keep],
                     "material": self.particles.material[self.conn[keep, 8]],
                     "body": self.particles.body[self.conn[keep, 8]]}

    def totals(self) -> dict[str, Any]:
        """Global element counts, energies and failures by body and cause; collective."""
        c = self.comm
        counts = np.empty_like(self.failure_counts)
        c.Allreduce(self.failure_counts, counts, op=MPI.SUM)
        return {
            "elements": c.allreduce(self.num_built),
            "failed_elements": c.allreduce(self.num_dropped
                                           + int(np.count_nonzero(~self.state.active))),
            "plastic_work": c.allreduce(self.plastic_work),
            "damage_energy": c.allreduce(self.damage_energy),
            "failed_by_cause": counts.tolist(),
        }

    def wave_speed_squared_shear(self) -> npt.NDArray[np.float64]:
        """Per owned particle, the shear term of its wave speed [cm2/us2]; collective.

        The largest 4/3 mu (1 - d) / rho0 over the particle's intact elements, on whichever
        rank they are (a reverse ghost update taking the maximum), and 0 where none is
        left: a particle whose elements have all failed carries no shear wave, and its step
        is bounded by its sound speed alone (or, free, by nothing but its approach).
        """
        st = self.state
        local = zeros((self._local_rows, 4))
        incidence.node_max(self.conn, np.ascontiguousarray(4.0 / 3.0 * self.mu * (1.0 - st.d)),
                           st.active, local)
        return self._reverse_add(local, largest=True)[:, 0] / self.particles.rho0
