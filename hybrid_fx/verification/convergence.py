"""Convergence measures of a problem run at several resolutions: order, and cost of accuracy.

Pure functions of arrays (no MPI, no files). A resolution is a cell size h [cm]; errors are
relative (dimensionless); costs are wall-clock seconds or particle counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


def power_fit(x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[float, float]:
    """Least-squares fit y = C x^p on log-log axes; returns (p, C).

    Zero or negative ``y`` values are left out (an exact answer has no order); with fewer
    than two usable points the result is (nan, nan).
    """
    x, y = np.asarray(x, float), np.abs(np.asarray(y, float))
    ok = (x > 0) & (y > 0) & np.isfinite(y)
    if np.count_nonzero(ok) < 2:
        return math.nan, math.nan
    p, logc = np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)
    return float(p), float(math.exp(logc))


def observed_order(cell_size: npt.ArrayLike, error: npt.ArrayLike) -> float:
    """Observed order of convergence p in |error| ~ h^p (nan if it cannot be fitted)."""
    return power_fit(cell_size, error)[0]


def needed_for(target: float, cell_size: npt.ArrayLike, error: npt.ArrayLike,
               cost: npt.ArrayLike) -> tuple[float, float]:
    """Cell size [cm] and cost at which the fitted |error| reaches ``target``.

    Both |error| ~ h^p and cost ~ h^q are fitted on the samples; the answer is read off the
    fits (an extrapolation when ``target`` is below every sample: say so when reporting).
    Returns (nan, nan) when the error does not fall with h (p <= 0) or cannot be fitted; if
    every sample already meets ``target``, the coarsest sample is returned as it is. An error
    that barely falls (p near 0) can put the answer beyond floating point: the cell size
    then reads 0 and the cost inf, rather than overflowing.
    """
    h, e, c = (np.asarray(a, float) for a in (cell_size, error, cost))
    if np.all(np.abs(e) <= target):
        k = int(np.argmax(h))
        return float(h[k]), float(c[k])
    p, ce = power_fit(h, e)
    q, cc = power_fit(h, c)
    if not (p > 0) or math.isnan(q):
        return math.nan, math.nan
    log_h = math.log(target / ce) / p  # in logs: h_t**q overflows for p near 0
    log_cost = math.log(cc) + q * log_h
    return math.exp(max(log_h, -745.0)), math.exp(log_cost) if log_cost < 709.0 else math.inf


#: Roache's safety factor of the grid-convergence index for a three-resolution study: the
#: error bar is this times |f_1 - f_extrapolated| (Roache 1998; Celik et al. 2008, ASME).
GCI_SAFETY = 1.25
#: Observed orders above this are not believed: three values that nearly agree at the two
#: finest resolutions can fit any order, and the extrapolation then says nothing.
MAX_ORDER = 6.0
#: Nor orders below this: changes that barely shrink fit a tiny order, whose extrapolation
#: (r^p f1 - f2) / (r^p - 1) lands arbitrarily far beyond the values (ISCL case 3's bumper
#: hole fitted 0.031 and extrapolated to -431 mm).
MIN_ORDER = 0.4


@dataclass(frozen=True)
class Richardson:
    """A quantity's convergence from its values at three or more resolutions.

    Attributes:
        status: "converged" (monotone, order in [MIN_ORDER, MAX_ORDER]), "exact" (the same
            value at the three finest), "oscillating" (changes of opposite sign), "stalled"
            (no change at one of the two steps), "diverging" (changes grow as the cells
            shrink), "order out of range", "extrapolation out of range" (beyond the
            quantity's bounds, a negative area say) or "too few values". Only "converged"
            and "exact" carry an extrapolation.
        order: Observed order p of the three finest resolutions [-] (nan unless fitted).
        extrapolated: Richardson's value at zero cell size (nan unless converged), in the
            quantity's unit.
        error_bar: GCI_SAFETY |f_1 - extrapolated|, f_1 the finest value (0 when exact; nan
            unless converged), in the quantity's unit.
        note: What the status rests on, in words.
    """

    status: str
    order: float
    extrapolated: float
    error_bar: float
    note: str


def richardson(cell_size: npt.ArrayLike, values: npt.ArrayLike, *,
               bounds: tuple[float, float] = (-math.inf, math.inf)) -> Richardson:
    """Observed order, extrapolated value and error bar from the three finest resolutions.

    For f = f0 + C h^p, the changes e21 = f2 - f1 and e32 = f3 - f2 between the finest three
    (f1 finest; cell size ratios r21 = h2/h1, r32 = h3/h2, any, not only 2) have the ratio
    e32 / e21 = r21^p (r32^p - 1) / (r21^p - 1), which rises with p: the order is its root
    (bisection), as in Celik et al. 2008; the extrapolation is (r21^p f1 - f2) / (r21^p - 1).
    Changes of opposite sign oscillate and are not fitted; nor are changes that grow as the
    cells shrink (a ratio below its p -> 0 limit ln r32 / ln r21).

    Args:
        cell_size: Cell size of each run (any length unit, > 0, all different).
        values: The quantity at each (non-finite values are left out).
        bounds: The range the quantity can take, in its unit (0 to inf for a size or an
            area): an extrapolation outside it is refused.
    """
    h, f = np.asarray(cell_size, float), np.asarray(values, float)
    ok = np.isfinite(f) & (h > 0)
    h, f = h[ok], f[ok]
    nan = math.nan
    if h.size < 3 or np.unique(h).size < h.size:
        return Richardson("too few values", nan, nan, nan,
                          f"{h.size} runs with distinct cell sizes and a value (3 needed)")
    order = np.argsort(h)[:3]
    (h1, h2, h3), (f1, f2, f3) = h[order], f[order]
    e21, e32 = f2 - f1, f3 - f2
    if e21 == 0.0 and e32 == 0.0:
        return Richardson("exact", nan, float(f1), 0.0, "the same value at the three finest")
    if e21 == 0.0 or e32 == 0.0:
        return Richardson("stalled", nan, nan, nan, f"changes {e32:.4g} then {e21:.4g} "
                          f"towards the finest: no trend to fit")
    if e21 * e32 < 0.0:
        return Richardson("oscillating", nan, nan, nan,
                          f"changes {e32:.4g} then {e21:.4g} towards the finest")
    r21, r32 = h2 / h1, h3 / h2
    target = math.log(abs(e32 / e21))

    def gap(p: float) -> float:  # ln of the changes' ratio at order p, less the observed
        return p * math.log(r21) + math.log(math.expm1(p * math.log(r32))
                                             / math.expm1(p * math.log(r21))) - target

    # The ratio rises with p from ln r32 / ln r21 at p -> 0: below that the changes grow.
    if target <= math.log(math.log(r32) / math.log(r21)):
        return Richardson("diverging", nan, nan, nan,
                          f"the change grows as the cells shrink ({e32:.4g} then {e21:.4g})")
    if gap(MAX_ORDER) < 0.0:
        return Richardson("order out of range", nan, nan, nan,
                          f"observed order above {MAX_ORDER:g}")
    lo, hi = 0.0, MAX_ORDER
    for _ in range(100):  # bisection: the ratio is monotone in p
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(max(mid, 1e-300)) < 0.0 else (lo, mid)
    p = 0.5 * (lo + hi)
    if p < MIN_ORDER:
        return Richardson("order out of range", float(p), nan, nan,
                          f"observed order {p:.3g}, below {MIN_ORDER:g}: the changes barely "
                          f"shrink, and no limit can be read from them")
    extrapolated = (r21**p * f1 - f2) / (r21**p - 1.0)
    if not bounds[0] <= extrapolated <= bounds[1]:
        return Richardson("extrapolation out of range", float(p), nan, nan,
                          f"order {p:.3g} extrapolates to {extrapolated:.4g}, outside "
                          f"[{bounds[0]:g}, {bounds[1]:g}]: the values fall faster than a "
                          f"converging power law")
    return Richardson("converged", float(p), float(extrapolated),
                      float(GCI_SAFETY * abs(f1 - extrapolated)),
                      f"order {p:.3g} from the three finest")
