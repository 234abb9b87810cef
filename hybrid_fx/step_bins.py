"""Power-of-two step bins per particle: assignment and the neighbour limiter (issue 11 item 4).

A particle in bin k steps with base * 2^k, base being the finest step of the run's current
cycle (what the global step is now). Its bin is the largest k with base * 2^k within its own
bound (:meth:`hybrid_fx.step_bounds.StepPolicy.particle_steps`), capped at ``max_level``.
The limiter then keeps listed neighbours at most one bin apart, so that a particle about to
be hit by a fast neighbour is not left on a long step (Saitoh & Makino 2009 use a factor
of 4, two bins; one bin is the stricter choice).

These are the building blocks and the measure of what bins would save
(:func:`update_fraction`, ``benchmarks/step_bins_potential.py``); the stepping itself does
not use them yet. All functions are local and pure: across ranks the caller exchanges the
halo's bins between limiter sweeps.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def assign_bins(own_step: npt.NDArray[np.float64], base_step: float, *,
                max_level: int) -> npt.NDArray[np.int64]:
    """Each particle's bin k >= 0: the largest with base_step * 2^k <= own_step; local.

    Args:
        own_step: Each particle's own stable step [us] (inf: unbounded).
        base_step: The finest step [us] (> 0), at most the smallest ``own_step``.
        max_level: The largest bin allowed [-] (>= 0).

    Raises:
        ValueError: If ``base_step`` is not positive or exceeds a particle's own step, an
            own step is NaN, or ``max_level`` is negative.
    """
    own = np.asarray(own_step, dtype=np.float64)
    if not base_step > 0.0:
        raise ValueError(f"base_step must be > 0 us, given {base_step!r}")
    if max_level < 0:
        raise ValueError(f"max_level must be >= 0, given {max_level}")
    if own.size and not np.all(own >= base_step):  # (a NaN own step fails this too)
        raise ValueError(f"base_step {base_step:.6g} us exceeds the smallest own step "
                         f"{np.min(own):.6g} us, or an own step is not a number")
    ratio = np.minimum(own / base_step, 2.0**max_level)
    k = np.floor(np.log2(ratio)).astype(np.int64)
    # log2 may round up across a power of two: step down where 2^k overshoots.
    k -= (np.ldexp(1.0, k) > ratio).astype(np.int64)
    return np.clip(k, 0, max_level)


def limit_bins(pi: npt.NDArray[np.int32], pj: npt.NDArray[np.int32],
               bins: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """The largest bins at or below ``bins`` with every pair (pi, pj) at most one apart; local.

    That is k_i = min over particles j of (bins_j + the pair graph's hop count from i to j):
    :func:`limit_sweep` until nothing changes (at most the largest bin's number of sweeps
    plus two).

    Args:
        pi: First particle of each pair (local index).
        pj: Second particle of each pair (local index).
        bins: Each local particle's bin before limiting.
    """
    k = np.array(bins, dtype=np.int64)
    free = np.ones(k.size, dtype=bool)
    for _ in range(int(k.max(initial=0)) + 2):
        new = limit_sweep(pi, pj, k, k, free)
        if np.array_equal(new, k):
            break
        k = new
    return k


def limit_sweep(pi: npt.NDArray[np.int32], pj: npt.NDArray[np.int32],
                local_bins: npt.NDArray[np.int64], owned_bins: npt.NDArray[np.int64],
                free: npt.NDArray[np.bool_]) -> npt.NDArray[np.int64]:
    """One Jacobi sweep of the limiter: the owned particles' new bins; local.

    Each free owned particle's bin is lowered to one above its finest neighbour's, every
    neighbour's taken from before the sweep (so a bin lowered within it is not passed on,
    and the result does not depend on how the particles are split over ranks).

    Args:
        pi: First particle of each pair (local index).
        pj: Second particle of each pair (local index).
        local_bins: The bins of the owned particles, then of the halo (from their owners).
        owned_bins: The owned particles' bins (the first rows of ``local_bins``).
        free: Which owned particles may change bin.
    """
    cand = local_bins.copy()
    np.minimum.at(cand, pi, local_bins[pj] + 1)
    np.minimum.at(cand, pj, local_bins[pi] + 1)
    return np.where(free, cand[: owned_bins.size], owned_bins)


def update_fraction(bins: npt.NDArray[np.int64]) -> float:
    """Particle updates per finest step with bins, over those of one global step [-]; local.

    A particle in bin k is updated once every 2^k finest steps.
    """
    k = np.asarray(bins)
    return float(np.ldexp(1.0, -k).mean()) if k.size else 1.0
