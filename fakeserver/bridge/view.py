"""What a still player sees of the field, as rcssserver writes it: the idle scene.

The daemon shows a player the real server's scene between sequences and when idle: at its
initial place off the field before kick-off (the s1 transcripts). The field's geometry is the
domain's (:mod:`sequences.cases.field`); the quantisation of distances and the rounding of
directions are the wire's (:mod:`fakeserver.protocol.numbers`), and meet here.

Sources (rcssserver 19): ``visualsenderplayer.cpp`` (visibility, distances, lines),
``Player::change_view`` / ``synch_see`` (visible angles).
"""

from __future__ import annotations

import math

import numpy as np

from sequences.cases.field import (
    LANDMARK_VERSION,
    LANDMARK_XY,
    LANDMARKS,
    LINES,
    PITCH_LENGTH,
    PITCH_WIDTH,
    VISIBLE_DISTANCE,
    norm_deg,
    visible_angle,
)
from sequences.cases.scene import SeenObject

from ..protocol.numbers import observed_distance, observed_distances

__all__ = ["see_from"]


def see_from(
    x: float,
    y: float,
    body_deg: float = 0.0,
    neck_deg: float = 0.0,
    *,
    version: int = 19,
    view_width: str = "normal",
    view_quality: str = "high",
    synch_see: bool = False,
    landmark_qstep: float = 0.01,
    flag_chg_far: float = 20.0,
    flag_chg_too_far: float = 40.0,
    max_observation: float = 125.096,
    rng: np.random.Generator | None = None,
) -> tuple[SeenObject, ...]:
    """The landmarks and lines a still player at (x, y) sees, as rcssserver computes them
    (landmark distance quantisation, integer directions (rounded half to even for v6+,
    truncated for v1-5, as the s1 transcripts show), the
    distance-change fields always below ``flag_chg_far``, never beyond ``flag_chg_too_far``
    and at random in between with rcssserver's probability; ``rng`` decides, a fixed seed
    when None). Other players and the ball are not modelled: the idle scene has neither in
    view."""
    rng = rng if rng is not None else np.random.default_rng(0)
    head = body_deg + neck_deg
    dx = LANDMARK_XY[:, 0] - x
    dy = LANDMARK_XY[:, 1] - y
    actual = np.hypot(dx, dy)
    ang = norm_deg(np.degrees(np.arctan2(dy, dx)) - head)
    half = visible_angle(view_width, synch_see) / 2.0
    in_view = (np.abs(ang) < half) & (actual < max_observation)
    close = ~in_view & (actual <= VISIBLE_DISTANCE)
    shown = (in_view | close) & (version >= LANDMARK_VERSION)
    dist = np.round(observed_distances(actual, landmark_qstep), 6)
    # v6+ round directions half to even (Rad2IDegRound); v1-5 truncate them (Rad2IDeg)
    direction = np.rint(ang) if version >= 6 else np.trunc(ang)
    p_no_chg = (dist - flag_chg_far) / (flag_chg_too_far - flag_chg_far)
    draws = rng.random(len(LANDMARKS))
    with_chg = ~((p_no_chg >= 1.0) | ((p_no_chg > 0.0) & (draws < p_no_chg)))
    low = view_quality == "low"
    out: list[SeenObject] = []
    for i in np.flatnonzero(shown):
        lm = LANDMARKS[i]
        d = int(direction[i]) + 0.0
        if close[i]:
            out.append(SeenObject(lm.kind, close=True, dist=None if low else float(dist[i]), dir=d))
        elif low:
            out.append(SeenObject(lm.kind, lm.marker, dir=d))
        elif with_chg[i]:
            # a still player sees still landmarks: no change
            out.append(
                SeenObject(
                    lm.kind, lm.marker, dist=float(dist[i]), dir=d, dist_chg=0.0, dir_chg=0.0
                )
            )
        else:
            out.append(SeenObject(lm.kind, lm.marker, dist=float(dist[i]), dir=d))
    out.extend(_lines(x, y, head, version, low, landmark_qstep))
    return tuple(out)


def _lines(x: float, y: float, head: float, version: int, low: bool, qstep: float) -> list:
    inside = abs(x) < PITCH_LENGTH / 2 and abs(y) < PITCH_WIDTH / 2
    max_lines = 1 if inside else 2
    out = []
    for marker, pos, vertical in LINES:
        if len(out) >= max_lines:
            break
        # the outward normal of the line as the player sees it (VisualSenderPlayerV1::sendLine)
        if marker == "l":
            normal = 0.0 if x < pos else math.pi
        elif marker == "r":
            normal = math.pi if x > pos else 0.0
        elif marker == "t":
            normal = math.pi / 2 if y < pos else -math.pi / 2
        else:
            normal = -math.pi / 2 if y > pos else math.pi / 2
        if vertical:
            player_2_line = pos - x
            start, stop = -PITCH_WIDTH / 2, PITCH_WIDTH / 2
        else:
            player_2_line = pos - y
            start, stop = -PITCH_LENGTH / 2, PITCH_LENGTH / 2
        sight = (normal - math.radians(head) + math.pi) % (2 * math.pi) - math.pi
        if abs(sight) >= math.pi / 2:
            continue
        intersect = player_2_line * math.tan(sight)
        intersect = y - intersect if vertical else intersect + x
        if intersect < start or intersect > stop:
            continue
        rel = math.degrees(sight - math.pi / 2 if sight > 0 else sight + math.pi / 2)
        ldir = round(rel) if version >= 6 else int(rel)
        if low:
            out.append(SeenObject("line", (marker,), dir=float(ldir)))
            continue
        dist = abs(player_2_line / math.cos(sight))
        out.append(
            SeenObject(
                "line", (marker,), dist=round(observed_distance(dist, qstep), 6), dir=float(ldir)
            )
        )
    return out
