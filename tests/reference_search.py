"""A plain, per-scene reference of the search's prefilter point (the agent's pose fitted to
its flags by Procrustes, the ball, the goals, the player counts), to check the vectorised
one (:func:`sequences.store_index.features`) against."""

from __future__ import annotations

import math

import numpy as np

from sequences.field import LANDMARKS
from sequences.search import _FLAG_XY, _RESIDUAL_TYPES, _SLOT_INDEX, SceneArrays
from sequences.similarity import CAP, TYPE_WEIGHTS


def reference_pose(xy: np.ndarray) -> tuple[float, float, float, float, bool]:
    """(x, y, cos h, sin h, ok): the agent's pose from its named flags (Procrustes)."""
    rel = xy[1 : 1 + len(LANDMARKS)]
    mask = ~np.isnan(rel[:, 0]) & ~np.isnan(_FLAG_XY[:, 0])
    if mask.sum() < 2:
        return 0.0, 0.0, 0.0, 0.0, False
    r = rel[mask]
    g = _FLAG_XY[mask]
    rc = r - r.mean(axis=0)
    gc = g - g.mean(axis=0)
    # the rotation h that best maps r onto g: atan2(sum r x g, sum r . g)
    cross = float((rc[:, 0] * gc[:, 1] - rc[:, 1] * gc[:, 0]).sum())
    dot = float((rc * gc).sum())
    h = math.atan2(cross, dot)
    c, s = math.cos(h), math.sin(h)
    rot = r.mean(axis=0) @ np.array([[c, s], [-s, c]])
    x, y = g.mean(axis=0) - rot
    return float(x), float(y), c, s, True


def reference_features(sa: SceneArrays) -> np.ndarray:
    """The prefilter's point for one scene (Euclidean distances approximate dissimilarity)."""
    w = TYPE_WEIGHTS
    f = np.zeros(14)
    if not sa.has_see:
        f[13] = 10.0  # far from every scene with a see
        return f
    x, y, c, s, ok = reference_pose(sa.xy)
    if ok:
        f[0:4] = (x / CAP * w["flag"], y / CAP * w["flag"], c * w["flag"], s * w["flag"])
    else:
        f[4] = w["flag"]
    for k, (slot, wt) in enumerate(
        (
            (0, w["ball"]),
            (_SLOT_INDEX[("goal", "l")], w["goal"]),
            (_SLOT_INDEX[("goal", "r")], w["goal"]),
        )
    ):
        px, py = sa.xy[slot]
        if np.isnan(px):
            f[5 + 2 * k : 7 + 2 * k] = (1.5 * wt, -1.5 * wt)  # "not seen": a point of its own
        else:
            f[5 + 2 * k : 7 + 2 * k] = (px / CAP * wt, py / CAP * wt)
    for k, t in enumerate(_RESIDUAL_TYPES):
        f[11 + k] = len(sa.residual.get(t, ())) / 4.0 * w[t]
    return f


