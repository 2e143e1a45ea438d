"""The time unit of an instance and the grids the model checker runs on.

:func:`exact_unit`: the largest q dividing every edge length and r(v) (the integer-time models of
:mod:`.timegrid` are then the instance itself).  :func:`model_check_grids`: the upper grid (plans)
and lower grid (proofs) of :mod:`.exact` and :mod:`.bounds`.
"""

from __future__ import annotations

import math

import numpy as np

from ..instance.model import Instance
from .timegrid import Grid, make_grid

MC_CAP = 40  # largest r(v) in steps the model checker is given


def exact_unit(inst: Instance) -> float | None:
    """The largest q with every edge length and r(v) an integer multiple of q, or None.

    With such a q the integer-time models of :mod:`.timegrid` are the instance itself.
    """
    L = inst.length_matrix
    return exact_unit_values(L[np.isfinite(L) & ~np.eye(inst.n, dtype=bool)], inst.r)


def exact_unit_values(*arrays: np.ndarray, max_den: int = 1000) -> float | None:
    """The largest q dividing every finite positive value given (None if none)."""
    from fractions import Fraction
    from math import gcd, lcm

    vals = [float(x) for a in arrays for x in np.ravel(a) if np.isfinite(x) and x > 0]
    fr = []
    for x in vals:
        f = Fraction(x).limit_denominator(max_den)
        if abs(float(f) - x) > 1e-9 * max(1.0, abs(x)):
            return None
        fr.append(f)
    if not fr:
        return None
    den = lcm(*[f.denominator for f in fr])
    g = 0
    for f in fr:
        g = gcd(g, int(f * den))
    return g / den if g else None


def model_check_grids(D: np.ndarray, r: np.ndarray, unit: float | None, *, cap: int = MC_CAP) -> tuple[Grid, Grid]:
    """(upper grid, lower grid) for the model checker.

    Both are the instance itself when it has an exact unit with max r / unit <= ``cap``.
    Otherwise the upper grid takes the finest step (unit times 1, 2, 3, ...) with max r / q <= cap,
    and the lower grid the coarsest unit multiple (or fraction of the shortest arc) not above the
    shortest arc, with the constraints of r(v) / q > cap dropped (a relaxation too).
    """
    n = len(r)
    off = ~np.eye(n, dtype=bool) & np.isfinite(D)
    dmin = float(D[off].min()) if off.any() else 1.0
    rmax = float(r[np.isfinite(r)].max())
    base = unit if unit is not None else dmin / 4
    q_up = base * max(1, math.ceil(rmax / (cap * base) - 1e-9))
    up = make_grid(D, r, q_up, side="upper")
    if unit is not None and abs(q_up - unit) < 1e-12:
        return up, up
    q_lo = unit * max(1, math.floor(dmin / unit + 1e-9)) if unit is not None and unit <= dmin else dmin
    r_lo = np.where(r / q_lo <= cap, r, np.inf)
    if not np.isfinite(r_lo).any():  # keep the tightest vertex at least
        k = int(np.argmin(r))
        r_lo[k] = r[k]
    return up, make_grid(D, r_lo, q_lo, side="lower")
