"""A share of answers (k of n) with its 95% interval: the Wilson score interval, which stays
inside [0, 1] and is sound for shares near 0 or 1 and for small n (mining's rare action
answered 1 of 72, or 634 of 883), where the normal approximation is not."""

from __future__ import annotations

import math

__all__ = ["wilson"]


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float] | None:
    """The Wilson score interval of ``k`` successes in ``n`` (None for n = 0)."""
    if n <= 0:
        return None
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    low = 0.0 if k == 0 else max(0.0, centre - half)  # exactly 0 and 1 at the ends, not
    high = 1.0 if k == n else min(1.0, centre + half)  # a rounding away from them
    return low, high
