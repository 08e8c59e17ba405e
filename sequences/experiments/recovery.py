"""How much of the gap connecting recovers: between the target after a jump (``without``)
and the target after its whole window (``whole``, none removed: the ceiling), the share
that the connecting problems (``with``) win back.

    recovered = (with - without) / (whole - without)

1 is the ceiling reached, 0 no better than the jump, below 0 worse than it. Its interval is
a percentile bootstrap over runs (the three conditions of a run are the same picks, so a
run is resampled whole), seeded: the same campaign gives the same interval.
"""

from __future__ import annotations

import numpy as np

__all__ = ["recovered"]


def _ratio(w: np.ndarray, wo: np.ndarray, c: np.ndarray) -> np.ndarray:
    gap = c - wo
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(gap) > 1e-12, (w - wo) / gap, np.nan)


def recovered(
    with_: dict, without: dict, whole: dict, level: float = 0.95, resamples: int = 4000, seed: int = 0
) -> dict | None:
    """``recovered`` from each condition's per-run global F (run -> F, the runs all three
    have): the ratio of the means over runs, and its bootstrap interval; None without a
    common run. The gap itself (``whole - without``) is given beside it: a ratio of a gap
    near zero means little."""
    runs = sorted(set(with_) & set(without) & set(whole))
    if not runs:
        return None
    w, wo, c = (np.array([d[r] for r in runs], dtype=float) for d in (with_, without, whole))
    point = float(_ratio(np.array(w.mean()), np.array(wo.mean()), np.array(c.mean())))
    out = {
        "recovered": None if np.isnan(point) else point,
        "low": None,
        "high": None,
        "gap": float(c.mean() - wo.mean()),
        "gained": float(w.mean() - wo.mean()),
        "runs": len(runs),
    }
    if len(runs) > 1:
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, len(runs), size=(resamples, len(runs)))
        boot = _ratio(w[idx].mean(axis=1), wo[idx].mean(axis=1), c[idx].mean(axis=1))
        boot = boot[~np.isnan(boot)]
        if boot.size:
            tail = (1.0 - level) / 2.0 * 100.0
            out["low"], out["high"] = (float(x) for x in np.percentile(boot, [tail, 100.0 - tail]))
    return out
