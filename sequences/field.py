"""A small model of rcssserver's field: landmarks, initial placement, view cone, visibility.

Enough to render what the real server shows a player who stands still: the scene a player
gets at its initial place off the field before kick-off (the s1 transcripts), which the
daemon sends between sequences and when idle.

Sources (rcssserver 19): ``landmarkreader.cpp`` (landmark positions and object versions, in
the order a see lists them), ``visualsenderplayer.cpp`` (visibility, distances, lines),
``Player::change_view`` / ``synch_see`` (visible angles), ``Stadium`` (initial placement:
left players at (-3 unum, -37), right at (3 unum, -37), all facing +x once the first step
ran). Coordinates are rcssserver's: x to the right goal, y downwards, angles clockwise.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from .scene import SeenObject

__all__ = [
    "PITCH_LENGTH",
    "PITCH_WIDTH",
    "VISIBLE_DISTANCE",
    "LANDMARKS",
    "Landmark",
    "initial_position",
    "visible_angle",
    "see_from",
]

PITCH_LENGTH = 105.0
PITCH_WIDTH = 68.0
GOAL_WIDTH = 14.02
PENALTY_AREA_LENGTH = 16.5
PENALTY_AREA_WIDTH = 40.32
FLAG_MARGIN = 5.0  # the line flags stand 5 m outside the field
VISIBLE_DISTANCE = 3.0  # Player::VISIBLE_DISTANCE
EPS = 1.0e-10


@attrs.frozen
class Landmark:
    kind: str  # flag | goal
    marker: tuple[str, ...]
    x: float
    y: float
    version: float  # the oldest protocol version that sees it


def _landmarks() -> tuple[Landmark, ...]:
    hl, hw = PITCH_LENGTH / 2, PITCH_WIDTH / 2
    gw = GOAL_WIDTH / 2
    px, pw = hl - PENALTY_AREA_LENGTH, PENALTY_AREA_WIDTH / 2
    out = [
        Landmark("flag", ("c",), 0.0, 0.0, 3.0),
        Landmark("flag", ("c", "t"), 0.0, -hw, 3.0),
        Landmark("flag", ("c", "b"), 0.0, hw, 3.0),
        Landmark("flag", ("r", "t"), hl, -hw, 3.0),
        Landmark("flag", ("r", "b"), hl, hw, 3.0),
        Landmark("flag", ("l", "t"), -hl, -hw, 3.0),
        Landmark("flag", ("l", "b"), -hl, hw, 3.0),
        Landmark("flag", ("g", "r", "b"), hl, gw, 3.0),
        Landmark("goal", ("r",), hl, 0.0, 3.0),
        Landmark("flag", ("g", "r", "t"), hl, -gw, 3.0),
        Landmark("flag", ("g", "l", "b"), -hl, gw, 3.0),
        Landmark("goal", ("l",), -hl, 0.0, 3.0),
        Landmark("flag", ("g", "l", "t"), -hl, -gw, 3.0),
        Landmark("flag", ("p", "r", "b"), px, pw, 3.0),
        Landmark("flag", ("p", "r", "c"), px, 0.0, 3.0),
        Landmark("flag", ("p", "r", "t"), px, -pw, 3.0),
        Landmark("flag", ("p", "l", "b"), -px, pw, 3.0),
        Landmark("flag", ("p", "l", "c"), -px, 0.0, 3.0),
        Landmark("flag", ("p", "l", "t"), -px, -pw, 3.0),
    ]
    ty, ry = hw + FLAG_MARGIN, hl + FLAG_MARGIN
    out.append(Landmark("flag", ("t", "0"), 0.0, -ty, 4.0))
    out += [Landmark("flag", ("t", "r", str(d)), float(d), -ty, 4.0) for d in (10, 20, 30, 40, 50)]
    out += [Landmark("flag", ("t", "l", str(d)), -float(d), -ty, 4.0) for d in (10, 20, 30, 40, 50)]
    out.append(Landmark("flag", ("b", "0"), 0.0, ty, 4.0))
    out += [Landmark("flag", ("b", "r", str(d)), float(d), ty, 4.0) for d in (10, 20, 30, 40, 50)]
    out += [Landmark("flag", ("b", "l", str(d)), -float(d), ty, 4.0) for d in (10, 20, 30, 40, 50)]
    out.append(Landmark("flag", ("r", "0"), ry, 0.0, 4.0))
    out += [Landmark("flag", ("r", "t", str(d)), ry, -float(d), 4.0) for d in (10, 20, 30)]
    out += [Landmark("flag", ("r", "b", str(d)), ry, float(d), 4.0) for d in (10, 20, 30)]
    out.append(Landmark("flag", ("l", "0"), -ry, 0.0, 4.0))
    out += [Landmark("flag", ("l", "t", str(d)), -ry, -float(d), 4.0) for d in (10, 20, 30)]
    out += [Landmark("flag", ("l", "b", str(d)), -ry, float(d), 4.0) for d in (10, 20, 30)]
    return tuple(out)


#: the 55 landmarks (53 flags, 2 goals) in the order rcssserver lists them in a see
LANDMARKS: tuple[Landmark, ...] = _landmarks()
_LM_XY = np.array([(lm.x, lm.y) for lm in LANDMARKS])
_LM_VERSION = np.array([lm.version for lm in LANDMARKS])
# the four lines: (marker, the line's coordinate, vertical?) in sendLines order l, r, t, b
_LINES = (
    ("l", -PITCH_LENGTH / 2, True),
    ("r", PITCH_LENGTH / 2, True),
    ("t", -PITCH_WIDTH / 2, False),
    ("b", PITCH_WIDTH / 2, False),
)


def initial_position(side: str, unum: int) -> tuple[float, float]:
    """Where rcssserver puts a player at init: off the field at the top, 3 m apart."""
    x = 3.0 * unum
    return (-x if side == "l" else x, -37.0)


def visible_angle(view_width: str, synch_see: bool) -> float:
    """The view cone's full width in degrees (``Player::change_view``; visible_angle 90)."""
    if synch_see:
        return {"narrow": 60.0, "normal": 120.0, "wide": 180.0}[view_width]
    return {"narrow": 45.0, "normal": 90.0, "wide": 180.0}[view_width]


def _quant_dist(d: np.ndarray, qstep: float) -> np.ndarray:
    q = np.exp(np.rint(np.log(d + EPS) / qstep) * qstep)
    return np.rint(q / 0.1) * 0.1


def _norm_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0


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
    dx = _LM_XY[:, 0] - x
    dy = _LM_XY[:, 1] - y
    actual = np.hypot(dx, dy)
    ang = _norm_deg(np.degrees(np.arctan2(dy, dx)) - head)
    half = visible_angle(view_width, synch_see) / 2.0
    in_view = (np.abs(ang) < half) & (actual < max_observation)
    close = ~in_view & (actual <= VISIBLE_DISTANCE)
    shown = (in_view | close) & (version >= _LM_VERSION)
    dist = np.round(_quant_dist(actual, landmark_qstep), 6)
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
    for marker, pos, vertical in _LINES:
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
        q = math.exp(round(math.log(dist + EPS) / qstep) * qstep)
        out.append(
            SeenObject("line", (marker,), dist=round(round(q / 0.1) * 0.1, 6), dir=float(ldir))
        )
    return out
