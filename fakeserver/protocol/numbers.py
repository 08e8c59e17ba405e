"""Number formatting and quantisation exactly as rcssserver 19 does them.

rcssserver writes every double with the default C++ ostream format: 6 significant digits,
``%g`` style, so ``0.00556216``, ``130600``, ``1e-05``, and ``-0`` for a negative zero.
Python's ``%g`` gives the same strings. Integers are written in full.

Quantisation follows ``utility.h`` (``Quantize(v, q) = rint(v / q) * q``; C's ``rint`` rounds half
to even, as Python's ``round`` does) and ``QuantizeObservation`` in ``visualsenderplayer.cpp``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "EPS",
    "format_double",
    "format_value",
    "quantize",
    "observed_distance",
    "observed_distances",
    "observed_changes",
    "rad2ideg_round",
    "c_int",
]

#: rcssserver's ``EPS`` (param.h)
EPS = 1.0e-10


def format_double(x: float) -> str:
    """``x`` as ``std::ostream << double`` writes it (default precision 6)."""
    return "%g" % x


def format_value(x: object) -> str:
    """A parameter value as rcssserver writes it: bool as 0/1, int in full, double as %g,
    string in double quotes."""
    if x is True:
        return "1"
    if x is False:
        return "0"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return "%g" % x
    if isinstance(x, str):
        return '"' + x + '"'
    raise TypeError(f"cannot format {x!r} as a parameter value")


def quantize(v: float, q: float) -> float:
    """``Quantize(v, q)`` of utility.h: ``v`` itself when ``q < EPS``."""
    if q < EPS:
        return v
    return round(v / q) * q


def observed_distance(actual: float, qstep: float, focus: float | None = None) -> float:
    """The distance a player sees, ``QuantizeObservation::calcDistImpl``.

    ``qstep`` is ``quantize_step`` (0.1) for moving objects and ``quantize_step_l`` (0.01) for
    landmarks. ``focus`` is the distance from the player's focus point (v18+, ``change_focus``) to
    the object; without a focus point it equals ``actual`` and the formula reduces to the classic
    ``Quantize(exp(Quantize(log(d + EPS), qstep)), 0.1)``.
    """
    quant = math.exp(quantize(math.log(actual + EPS), qstep))
    if focus is None:
        observed = quant
    else:
        quant_focus = math.exp(quantize(math.log(focus + EPS), qstep))
        observed = max(0.0, actual - ((focus - quant_focus) + (actual - quant)) / 2.0)
    return quantize(observed, 0.1)


def observed_distances(actual: np.ndarray, qstep: float) -> np.ndarray:
    """Vectorised :func:`observed_distance` without a focus point (numpy's ``rint`` rounds half to
    even, as C's does)."""
    actual = np.asarray(actual, dtype=float)
    quant = np.exp(np.rint(np.log(actual + EPS) / qstep) * qstep)
    return np.rint(quant / 0.1) * 0.1


def observed_changes(
    rel_pos: tuple[float, float],
    rel_vel: tuple[float, float],
    actual_dist: float,
    noisy_dist: float,
    dir_qstep: float = 0.1,
) -> tuple[float, float]:
    """(dist_chg, dir_chg) of a seen object, ``QuantizeObservation::calcVel``.

    ``rel_pos`` is the object's position minus the observer's, ``rel_vel`` its velocity minus the
    observer's, both in global coordinates. ``dir_qstep`` is ``quantize_step_dir`` (0.1).
    """
    if actual_dist == 0.0:
        return 0.0, 0.0
    ex, ey = rel_pos[0] / actual_dist, rel_pos[1] / actual_dist
    vx, vy = rel_vel
    dist_chg = vx * ex + vy * ey
    dir_chg = (vy * ex - vx * ey) / actual_dist * (180.0 / math.pi)
    dir_chg = 0.0 if dir_chg == 0.0 else quantize(dir_chg, dir_qstep)
    dist_chg = noisy_dist * quantize(dist_chg / actual_dist, 0.02)
    return dist_chg, dir_chg


def c_int(x: float) -> int:
    """C's ``(int)`` of a double as x86-64 computes it (``cvttsd2si``): truncated toward zero,
    and INT_MIN for NaN, the infinities and anything outside the 32-bit range."""
    if not math.isfinite(x) or not -(2**31) <= x < 2**31:
        return -(2**31)
    return int(x)


def rad2ideg_round(rad: float) -> int:
    """``Rad2IDegRound`` of utility.h: degrees rounded half to even, as an int."""
    return int(round(rad * 180.0 / math.pi))
