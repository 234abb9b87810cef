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
velocities -> kernel density -> EOS -> halo of m P/rho^2, c, theta -> pair forces.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.eos import eos_arrays, stack_tables
from hybrid_fx.halo import SpatialHalo
from hybrid_fx.materials import Material
from hybrid_fx.particles import deformation, kernels, state
from hybrid_fx.particles.lattice import ParticleSet
from hybrid_fx.particles.neighbours import neighbour_pairs
from hybrid_fx.scene import DENSITY_MODELS

log = logging.getLogger(__name__)

#: 1/(2 alpha^3) of eq 5: equal pair stiffness of the two kernels at first contact for an
#: interior BCC particle (nhat = 8, 2 h = rest distance): 3/(8 r0) = beta / (2 h).
KERNEL_BETA = 3.0 / 8.0
#: Verlet skin as a fraction of the kernel reach.
SKIN_FRACTION = 0.25
BLOCK = 7
#: Floor of the entropy variable X = exp(s/c_v): conduction may cool a particle, never to 0 K.
_X_MIN = 1e-300


class InitialContact(ValueError):
    """Bodies placed so close that they interact at t = 0 (a scene mistake)."""


class NumericalBlowUp(RuntimeError):
    """The state became non-physical; the message says which particle, what and when."""


@dataclass(frozen=True)
class Dissipation:
    """Dimensionless coefficients of the numerical viscosity (eq 27) and conduction (eq 30)."""

    linear: float
    quadratic: float
    conduction: float


@dataclass
class Fields:
    """Owned particles' derived fields at the last evaluation (for output and diagnostics)."""

    rho: npt.NDArray[np.float64]
    pressure: npt.NDArray[np.float64]
    temperature: npt.NDArray[np.float64]
    sound_speed: npt.NDArray[np.float64]
    internal_energy: npt.NDArray[np.float64]


class ParticleModel:
    """Right-hand side of the particle terms for one rank's owned particles.

    Args:
        comm: Communicator of the particle set.
        particles: This rank's owned particles.
        materials: Materials indexed by ``particles.material``.
        dissipation: Viscosity and conduction coefficients.
        strength: Build the element terms for materials with a shear modulus.
        density: One of :data:`DENSITY_MODELS`.
    """

    def __init__(self, comm: MPI.Comm, particles: ParticleSet, materials: list[Material], *,
                 dissipation: Dissipation, strength: bool = True, density: str = "kernel"):
        if density not in DENSITY_MODELS:
            raise ValueError(f"density must be one of {DENSITY_MODELS}, got {density!r}")
        self.density = density
        #: The first non-finite derived field seen (text for the blow-up diagnosis), or "".
        self.first_bad_field = ""
        self._last_x: npt.NDArray[np.float64] | None = None  # positions at the last evaluation
        # A^-1 and usable stencils of the deformation-gradient density, set at rest.
        self._a_inv: npt.NDArray[np.float64] | None = None
        self._usable = np.zeros(particles.size_local, dtype=bool)
        #: Owned particles whose reference density was rho0 / det F at the last evaluation.
        self.gradient_density_count = 0
        self.comm = comm
        self.particles = particles
        self.dissipation = dissipation
        self.eos_params, self.eos_tables = stack_tables([m.reference_table() for m in materials])
        self.cv = np.array([m.specific_heat for m in materials])[particles.material]
        reach = max(2.0 * float(particles.h.max(initial=0.0)),
                    float(particles.ref_rest.max(initial=0.0)))
        self.kernel_reach = comm.allreduce(reach, op=MPI.MAX)
        self.skin = SKIN_FRACTION * self.kernel_reach
        self.halo = SpatialHalo(comm, reach=self.kernel_reach + self.skin)
        self._x_built: npt.NDArray[np.float64] | None = None
        self.rebuilds = 0
        self.evaluations = 0
        self.max_halo = 0
        self.dt_stable = np.inf
        # Step bound from the neighbour skin: no particle may move more than half the skin
        # in one step, or a body in free flight could jump from outside the neighbour lists
        # deep into contact within one step (the CFL bound knows only cold sound speeds
        # until contact; at 70 km/s that step put 3.7% of the energy in, docs/stability.md).
        self.dt_travel = np.inf
        self.fields: Fields | None = None
        self._limit_radii_at_rest()
        self.elements = None
        has_strength = any(m.shear_modulus > 0 for m in materials) and strength
        if has_strength:
            from hybrid_fx.elements.terms import ElementTerms

            terms = ElementTerms(comm, particles, materials)
            if comm.allreduce(terms.size_local) > 0:
                self.elements = terms
        self._shear_c2 = (self.elements.wave_speed_squared_shear() if self.elements
                          else np.zeros(particles.size_local))

    # -- state layout ------------------------------------------------------------------
    @property
    def size_local(self) -> int:
        """Number of owned particles."""
        return self.particles.size_local

    def initial_state(self, velocity: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Blocked state (n, 7) at rest entropy, with velocities (n, 3) [cm/us]."""
        y = np.zeros((self.size_local, BLOCK))
        y[:, :3] = self.particles.x
        y[:, 3:6] = self.particles.mass[:, None] * velocity
        y[:, 6] = 1.0  # s = 0: the reference isentrope
        return y

    def entropy(self, y: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Total entropy S = m c_v ln X of each owned particle [Mbar cm3/kK] (local)."""
        return self.particles.mass * self.cv * np.log(np.maximum(y[:, 6], _X_MIN))

    def entropy_variable(self, S: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """The state's X = exp(S / (m c_v)) for total entropies S (local)."""
        return np.exp(S / (self.particles.mass * self.cv))

    # -- neighbour bookkeeping -----------------------------------------------------------
    def _needs_rebuild(self, x: npt.NDArray[np.float64]) -> bool:
        if self._x_built is None:
            return True
        moved = state.max_displacement_squared(x, self._x_built)
        return bool(self.comm.allreduce(moved, op=MPI.MAX) > (0.5 * self.skin) ** 2)

    def _rebuild(self, x: npt.NDArray[np.float64]) -> None:
        ps = self.particles
        self.halo.build(x)
        h = self.halo
        static = np.column_stack([ps.mass, ps.rho0, ps.h, ps.nhat, self.cv, ps.x, self._usable])
        self._lf = np.concatenate([static, h.exchange(static)])
        # Contiguous columns for the kernels, made once per rebuild, not once per evaluation.
        self._columns = tuple(np.ascontiguousarray(self._lf[:, k]) for k in range(5))
        self._x0_l = np.ascontiguousarray(self._lf[:, 5:8])
        ints = np.column_stack([ps.kind.astype(np.int64), ps.key, ps.material.astype(np.int64),
                                ps.body.astype(np.int64)])
        self._li = np.concatenate([ints, h.exchange(ints)])
        self._lref_keys = np.concatenate([ps.ref_keys, h.exchange(ps.ref_keys)])
        self._lref_rest = np.concatenate([ps.ref_rest, h.exchange(ps.ref_rest)])
        self._x_built = x.copy()
        self.rebuilds += 1
        self.max_halo = max(self.max_halo, h.num_ghosts)
        self._need_pairs = True

    def _pairs(self, xl: npt.NDArray[np.float64]) -> None:
        kind = np.ascontiguousarray(self._li[:, 0].astype(np.int32))
        key = np.ascontiguousarray(self._li[:, 1])
        self.pi, self.pj, self.r0 = neighbour_pairs(
            xl, cutoff=self.kernel_reach + self.skin, num_owned=self.size_local, kind=kind,
            key=key, ref_keys=self._lref_keys, ref_rest=self._lref_rest)
        self._need_pairs = False
        if self.density == "deformation_gradient" and self._a_inv is not None:
            self.r0 = deformation.bonded_pairs(self.pi, self.pj, self.r0, self._x0_l,
                                               self._lf[:, 2], self._li[:, 3],
                                               self._lf[:, 8] > 0.5)

    def _limit_radii_at_rest(self) -> None:
        """Shrink h_p where a non-reference pair of one body sits inside the eq 5 support.

        On a distorted hex (short edges, the block-structured sphere's shell) two corners of
        one cell can be closer than 2 h_p, and eq 5 would then raise the density at rest.
        Capping h_p at half the nearest non-reference rest distance keeps rho = rho0 exactly
        in the reference configuration. Collective.
        """
        x = self.particles.x
        self._rebuild(x)
        xl = np.concatenate([x, self.halo.exchange(x)])
        self._pairs(xl)
        other = self.r0 == 0.0
        pi, pj = self.pi[other], self.pj[other]
        r = np.linalg.norm(xl[pi] - xl[pj], axis=1)
        body = self._li[:, 3]
        same = body[pi] == body[pj]
        h = self._lf[:, 2].copy()
        cap = 0.5 * r * (1.0 - 1e-6)
        np.minimum.at(h, pi[same], cap[same])
        np.minimum.at(h, pj[same], cap[same])
        n = self.size_local
        self.radii_capped = int(np.count_nonzero(h[:n] < self.particles.h))
        self.particles.h = np.ascontiguousarray(h[:n])
        if self.density == "deformation_gradient":
            # A_i = sum D D^T of each owned particle's reference bonds, all present at rest.
            a_sum = np.zeros((xl.shape[0], 3, 3))
            count = np.zeros(xl.shape[0], dtype=np.int64)
            deformation.bond_sums(self.pi, self.pj, self.r0, xl, xl, a_sum, count,
                                  np.ones(xl.shape[0]))
            imbalance = deformation.stencil_imbalance(self.pi, self.pj, self.r0, xl)
            self._a_inv, self._usable = deformation.stencil_inverse(
                a_sum[:n], count[:n], self.particles.nhat, imbalance[:n])
        self._x_built = None  # halo copies of h are stale: rebuild at the first evaluation
        hl = self._lf[:, 2]
        touching = (~same) & ((r < 2 * hl[pi]) | (r < 2 * hl[pj]))
        gap = float(r[touching].min()) if touching.any() else np.inf
        gap = self.comm.allreduce(gap, op=MPI.MIN)
        if np.isfinite(gap):
            raise InitialContact(
                f"two bodies start within the contact kernel's reach (closest particles "
                f"{gap:.4g} cm apart, reach up to {self.kernel_reach:.4g} cm): move them apart")

    # -- right-hand side -----------------------------------------------------------------
    def rates(self, t: float, y: npt.NDArray[np.float64],
              out: npt.NDArray[np.float64] | None = None) -> npt.NDArray[np.float64]:
        """d/dt of the blocked state (n, 7), written into ``out`` if given; collective on comm.

        Raises:
            NumericalBlowUp: If a position, momentum, entropy or derived field is not finite
                (raised on every rank, from a collective check).
        """
        n = self.size_local
        x = np.ascontiguousarray(y[:, :3])
        m = self.particles.mass
        v = np.empty((n, 3))
        vmax2 = state.velocities(y, m, v)
        self._check_finite(t, y)
        if self._needs_rebuild(x):
            self._rebuild(x)
        if self.comm.size > 1:
            xv = np.column_stack([x, v])
            xv = np.concatenate([xv, self.halo.exchange(xv)])
            xl, vl = np.ascontiguousarray(xv[:, :3]), np.ascontiguousarray(xv[:, 3:])
        else:  # no halo: skip the copies
            xl, vl = x, v
        if self._need_pairs:
            self._pairs(xl)
        mass_l, rho0_l, h_l, nhat_l, cv_l = self._columns
        rho_ref, rho_contact = rho0_l.copy(), np.zeros(xl.shape[0])
        kernels.kernel_density(self.pi, self.pj, self.r0, xl, rho0_l, h_l, nhat_l, KERNEL_BETA,
                               rho_ref, rho_contact)
        if self.density == "deformation_gradient":
            rho_f, weighted, excess, f_inv_t = self._gradient_density(xl, rho_ref[:n])
            rho_o = np.where(rho_f > 0.0, rho_f, rho_ref[:n]) + rho_contact[:n]
            self.gradient_density_count = int(np.count_nonzero(rho_f))
        else:
            rho_o = rho_ref[:n] + rho_contact[:n]
        s = self.cv * np.log(np.maximum(y[:, 6], _X_MIN))
        u, p, theta, c = (np.empty(n) for _ in range(4))
        eos_arrays(self.particles.material, rho_o, s, self.eos_params, self.eos_tables,
                   u, p, theta, c)
        a = m * p / rho_o**2
        if self.density == "deformation_gradient":
            # G_i = a_i rho_F F^-T A^-1 (0 where eq 4 holds); eq 4's own terms then drop out.
            assert self._a_inv is not None
            g = (a * weighted)[:, None, None] * np.matmul(f_inv_t, self._a_inv)
            a_ref = np.where(rho_f > 0.0, 0.0, a)
            act = np.column_stack([a, c, theta, a_ref, a * excess, g.reshape(n, 9)])
        elif self.comm.size > 1:
            act = np.column_stack([a, c, theta])
        if self.comm.size > 1:
            act = np.concatenate([act, self.halo.exchange(act)])
        if self.density == "kernel" and self.comm.size == 1:
            a_l, c_l, th_l = a, c, theta  # no halo: skip the copies
        else:
            a_l, c_l, th_l = (np.ascontiguousarray(act[:, k]) for k in range(3))
        if self.density == "deformation_gradient":
            a_ref_l = np.ascontiguousarray(act[:, 3])
            q_l = np.ascontiguousarray(act[:, 4])
            g_l = np.ascontiguousarray(act[:, 5:14])
        else:
            a_ref_l = a_l
        nl = xl.shape[0]
        force = np.zeros((nl, 3))
        diss, heat, closing, damping = (np.zeros(nl) for _ in range(4))
        d = self.dissipation
        kernels.pair_forces(self.pi, self.pj, self.r0, xl, vl, rho0_l, h_l, nhat_l, KERNEL_BETA,
                            a_l, a_ref_l, mass_l, c_l, th_l, cv_l, d.linear, d.quadratic,
                            d.conduction, force, diss, heat, closing, damping)
        if self.density == "deformation_gradient":
            deformation.bond_forces(self.pi, self.pj, self.r0, xl, self._x0_l, g_l, q_l, force)
        if self.elements is not None:
            force[:n] += self.elements.forces(x)
        self.fields = Fields(rho_o, p, theta, c, u)
        # Elements add the shear wave speed: c^2 + 4/3 mu / rho0.
        c_wave = np.sqrt(c * c + self._shear_c2) if self.elements is not None else c
        self.dt_stable = min(self.dt_stable, kernels.stable_step(
            self.particles.h, self.particles.rho0, rho_o, c_wave, closing, damping, d.linear,
            d.quadratic, n))
        if vmax2 > 0.0:
            self.dt_travel = min(self.dt_travel, 0.5 * self.skin / np.sqrt(vmax2))
        self._note_bad_fields(t, y, {"density": rho_o, "pressure": p, "temperature": theta,
                                     "sound speed": c, "force": force[:n]})
        self._last_x = x
        self.evaluations += 1
        if out is None:
            out = np.empty_like(y)
        out[:, :3] = v
        out[:, 3:6] = force[:n]
        theta_s = theta / np.maximum(y[:, 6], _X_MIN)
        out[:, 6] = (diss[:n] - heat[:n]) / (m * self.cv * theta_s)
        return out

    def _gradient_density(self, xl: npt.NDArray[np.float64], rho_kernel: npt.NDArray[np.float64]
                          ) -> tuple[npt.NDArray[np.float64], ...]:
        """Owned rho_eff where it exceeds eq 4 (else 0), w rho_F, w (rho_F - rho0), F^-T."""
        n = self.size_local
        b = np.zeros((xl.shape[0], 3, 3))
        count = np.zeros(xl.shape[0], dtype=np.int64)
        w = np.ones(xl.shape[0])
        deformation.bond_sums(self.pi, self.pj, self.r0, xl, self._x0_l, b, count, w)
        rho_f, weighted, excess = np.zeros(n), np.zeros(n), np.zeros(n)
        f_inv_t = np.zeros((n, 3, 3))
        deformation.gradient_density(b[:n], self._a_inv, self._usable, count[:n],
                                     self.particles.nhat, w[:n], self.particles.rho0,
                                     np.ascontiguousarray(rho_kernel), rho_f, weighted, excess,
                                     f_inv_t)
        return rho_f, weighted, excess, f_inv_t

    def _check_finite(self, t: float, y: npt.NDArray[np.float64]) -> None:
        """Raise NumericalBlowUp on every rank if any owned state is not finite; collective.

        The diagnosis names the particle (lowest key), the quantity, its body and material,
        and the first non-finite derived field seen in an earlier evaluation, if any.
        """
        first = -1
        if not np.isfinite(float(y.sum())):  # one sum; search only when it is not finite
            bad = ~np.all(np.isfinite(y), axis=1)
            if bad.any():  # (a finite sum can overflow: then nothing is wrong)
                first = int(self.particles.key[np.argmax(bad)])
        none = np.iinfo(np.int64).max
        worst = self.comm.allreduce(first if first >= 0 else none, op=MPI.MIN)
        if worst == none:
            return
        here = np.flatnonzero(self.particles.key == worst)
        detail = ""
        if here.size:
            i = int(here[0])
            cols = ~np.isfinite(y[i])
            what = " and ".join(name for name, c in (("position", cols[:3].any()),
                                                     ("momentum", cols[3:6].any()),
                                                     ("entropy", cols[6])) if c)
            detail = (f"non-finite {what} of particle {worst} at t = {t:.6g} us (body "
                      f"{int(self.particles.body[i])}, material "
                      f"{int(self.particles.material[i])}")
            if self._last_x is not None:
                detail += f", last position {np.array2string(self._last_x[i], precision=4)} cm"
            detail += ")"
        text = self.comm.allreduce(detail, op=MPI.MAX)  # the owner's text (others send "")
        first_field = self.comm.allreduce(self.first_bad_field, op=MPI.MAX)
        if first_field:
            text += f"; first non-finite derived field: {first_field}"
        raise NumericalBlowUp(text)

    def _note_bad_fields(self, t: float, y: npt.NDArray[np.float64],
                         fields: dict[str, npt.NDArray[np.float64]]) -> None:
        """Remember the first non-finite derived field (local; reported by _check_finite).

        Every evaluation calls this, so the common case is one sum per field: only a
        non-finite sum (a NaN or inf somewhere) pays for the search.
        """
        if self.first_bad_field or np.isfinite(sum(float(f.sum()) for f in fields.values())):
            return
        for name, f in fields.items():
            bad = ~np.isfinite(f) if f.ndim == 1 else ~np.all(np.isfinite(f), axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                self.first_bad_field = (
                    f"{name} of particle {int(self.particles.key[i])} at t = {t:.6g} us "
                    f"(density {float(fields['density'][i]):.6g} g/cm3, entropy variable "
                    f"{float(y[i, 6]):.6g})")
                return

    def take_step_bounds(self) -> tuple[float, float]:
        """Global (stable step, skin travel step) since the last call [us]; collective.

        The first is the CFL bound before the Courant factor; the second, half the neighbour
        skin over the fastest particle's speed, applies as it is.
        """
        # One buffer reduction for both (the pickle-based allreduce cannot take MIN of an
        # array: it fails on the root and leaves the other ranks waiting).
        dt = np.empty(2)
        self.comm.Allreduce(np.array([self.dt_stable, self.dt_travel]), dt, op=MPI.MIN)
        self.dt_stable = self.dt_travel = np.inf
        return float(dt[0]), float(dt[1])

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

    def after_step(self, y: npt.NDArray[np.float64], dt: float, t: float = np.nan
                   ) -> npt.NDArray[np.float64] | None:
        """Once-per-step element updates (plastic flow, damage); the new state or None.

        The stored energy they release goes to the particles' entropy exactly:
        u(rho, s + ds) - u(rho, s) = de gives ds = c_v ln(1 + de / (c_v theta)) for the EOS
        form of :mod:`hybrid_fx.eos` (theta from the step's last evaluation). Collective.

        Raises:
            NumericalBlowUp: If an element's internal state became non-finite (on every
                rank), naming the quantity, the element and the time ``t`` [us].
        """
        if self.elements is None:
            return None
        assert self.fields is not None
        released = self.elements.inelastic_update(
            np.ascontiguousarray(y[:, :3]), self.fields.temperature, dt,
            v=y[:, 3:6] / self.particles.mass[:, None])
        bad = self.comm.allreduce(self.elements.first_non_finite(), op=MPI.MAX)
        if bad:
            raise NumericalBlowUp(f"non-finite {bad} at t = {t:.6g} us")
        m = self.particles.mass
        theta = self.fields.temperature
        out = y.copy()
        # X' = X (1 + de / (c_v theta)): the exact credit in the entropy variable.
        out[:, 6] *= 1.0 + released / (m * self.cv * theta)
        return out

    def extremes(self, y: npt.NDArray[np.float64]) -> str:
        """The fastest and the hottest particle of state y, as text; collective.

        Uses the temperatures of the last evaluation, which must have been at this state.
        """
        assert self.fields is not None
        speed = np.linalg.norm(y[:, 3:6], axis=1) / self.particles.mass
        local = []
        for values in (speed, self.fields.temperature):
            k = int(np.argmax(values)) if values.size else -1
            local.append((float(values[k]), int(self.particles.key[k])) if k >= 0
                         else (-np.inf, -1))
        fast, hot = (max(r[j] for r in self.comm.allgather(local)) for j in range(2))
        return (f"fastest particle {fast[1]} at {fast[0] * 10:.4g} km/s, hottest particle "
                f"{hot[1]} at {hot[0] * 1000:.4g} K")

    def momentum(self, y: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Global linear momentum [g cm/us]; collective."""
        return np.asarray(self.comm.allreduce(y[:, 3:6].sum(axis=0), op=MPI.SUM))
