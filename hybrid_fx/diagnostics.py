"""Blow-up diagnoses: which particle went non-finite, what, when; the extreme particles.

A run that goes wrong stops with a message that names the particle (by its rank-independent
key), the quantity, the time, its body and material, and the first non-finite derived field
an earlier evaluation met. The checks cost one sum per array when all is well.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.particles.lattice import ParticleSet


class NumericalBlowUp(RuntimeError):
    """The state became non-physical; the message says which particle, what and when."""


def check_finite(comm: MPI.Comm, t: float, y: npt.NDArray[np.float64], particles: ParticleSet,
                 *, last_x: npt.NDArray[np.float64] | None, first_bad_field: str) -> None:
    """Raise NumericalBlowUp on every rank if any owned state is not finite; collective.

    Args:
        comm: The particles' communicator.
        t: Time of the state [us].
        y: Owned blocked states (n, 7).
        particles: The owned particles.
        last_x: Positions at the last evaluation [cm], quoted in the diagnosis, or None.
        first_bad_field: This rank's note of the first non-finite derived field ("" if none).
    """
    first = -1
    if not np.isfinite(float(y.sum())):  # one sum; search only when it is not finite
        bad = ~np.all(np.isfinite(y), axis=1)
        if bad.any():  # (a finite sum can overflow: then nothing is wrong)
            first = int(particles.key[np.argmax(bad)])
    none = np.iinfo(np.int64).max
    worst = comm.allreduce(first if first >= 0 else none, op=MPI.MIN)
    if worst == none:
        return
    here = np.flatnonzero(particles.key == worst)
    detail = ""
    if here.size:
        i = int(here[0])
        cols = ~np.isfinite(y[i])
        what = " and ".join(name for name, c in (("position", cols[:3].any()),
                                                 ("momentum", cols[3:6].any()),
                                                 ("entropy", cols[6])) if c)
        detail = (f"non-finite {what} of particle {worst} at t = {t:.6g} us (body "
                  f"{int(particles.body[i])}, material {int(particles.material[i])}")
        if last_x is not None:
            detail += f", last position {np.array2string(last_x[i], precision=4)} cm"
        detail += ")"
    text = comm.allreduce(detail, op=MPI.MAX)  # the owner's text (others send "")
    first_field = comm.allreduce(first_bad_field, op=MPI.MAX)
    if first_field:
        text += f"; first non-finite derived field: {first_field}"
    raise NumericalBlowUp(text)


def first_bad_field(t: float, y: npt.NDArray[np.float64], particles: ParticleSet,
                    fields: dict[str, npt.NDArray[np.float64]]) -> str:
    """The first non-finite derived field of the owned particles, as text ("" if none); local.

    ``fields`` must hold "density"; the common case costs one sum per field.
    """
    if np.isfinite(sum(float(f.sum()) for f in fields.values())):
        return ""
    for name, f in fields.items():
        bad = ~np.isfinite(f) if f.ndim == 1 else ~np.all(np.isfinite(f), axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            return (f"{name} of particle {int(particles.key[i])} at t = {t:.6g} us "
                    f"(density {float(fields['density'][i]):.6g} g/cm3, entropy variable "
                    f"{float(y[i, 6]):.6g})")
    return ""


def extremes(comm: MPI.Comm, y: npt.NDArray[np.float64], particles: ParticleSet,
             temperature: npt.NDArray[np.float64]) -> str:
    """The fastest and the hottest particle of state y, as text; collective.

    ``temperature`` [kK] must be of state y.
    """
    speed = np.linalg.norm(y[:, 3:6], axis=1) / particles.mass
    local = []
    for values in (speed, temperature):
        k = int(np.argmax(values)) if values.size else -1
        local.append((float(values[k]), int(particles.key[k])) if k >= 0 else (-np.inf, -1))
    fast, hot = (max(r[j] for r in comm.allgather(local)) for j in range(2))
    return (f"fastest particle {fast[1]} at {fast[0] * 10:.4g} km/s, hottest particle "
            f"{hot[1]} at {hot[0] * 1000:.4g} K")


#: A particle's cell-size equivalent is this times its radius h_p: on a cube of edge a,
#: h_p is half the corner-centre distance a sqrt(3) / 2, so 4 h_p / sqrt(3) = a.
CELL_SIZE_PER_RADIUS = 4.0 / np.sqrt(3.0)


def cell_sizes_by_body(comm: MPI.Comm, particles: ParticleSet, names: list[str]
                       ) -> dict[str, dict[str, float]]:
    """Median and smallest cell-size equivalent 4 h_p / sqrt(3) [cm] of each body; collective.

    h_p is the radius after the at-rest cap, the spacing the wave step bound uses, so the
    smallest value names the cells that set the step before contact. Every rank returns the
    same mapping (body name -> {"median", "min"}).
    """
    ell = CELL_SIZE_PER_RADIUS * particles.h
    parts = comm.gather((particles.body, ell), root=0)
    out: dict[str, dict[str, float]] | None = None
    if comm.rank == 0:
        assert parts is not None
        body = np.concatenate([p[0] for p in parts])
        sizes = np.concatenate([p[1] for p in parts])
        out = {}
        for k, name in enumerate(names):
            mine = sizes[body == k]
            if mine.size:
                out[name] = {"median": float(np.median(mine)), "min": float(mine.min())}
    return comm.bcast(out, root=0)
