"""A small model of rcssserver's field: landmarks, lines, initial placement, the view cone.

Geometry only: how a player's view of it is quantised and written is the wire's business
(:mod:`fakeserver.bridge.view` renders what a still player sees, the idle scene the daemon
sends between sequences).

Sources (rcssserver 19): ``landmarkreader.cpp`` (landmark positions and object versions, in
the order a see lists them), ``visualsenderplayer.cpp`` (visibility, distances, lines),
``Player::change_view`` / ``synch_see`` (visible angles), ``Stadium`` (initial placement:
left players at (-3 unum, -37), right at (3 unum, -37), all facing +x once the first step
ran). Coordinates are rcssserver's: x to the right goal, y downwards, angles clockwise.
"""

from __future__ import annotations

import attrs
import numpy as np

__all__ = [
    "PITCH_LENGTH",
    "PITCH_WIDTH",
    "VISIBLE_DISTANCE",
    "LANDMARKS",
    "Landmark",
    "initial_position",
    "visible_angle",
    "norm_deg",
    "LINES",
    "LANDMARK_XY",
    "LANDMARK_VERSION",
    "VISIBLE_DISTANCE",
    "EPS",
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
#: the landmarks' field coordinates, (55, 2), and the oldest version that sees each
LANDMARK_XY = np.array([(lm.x, lm.y) for lm in LANDMARKS])
LANDMARK_VERSION = np.array([lm.version for lm in LANDMARKS])
#: the four lines: (marker, the line's coordinate, vertical?) in sendLines order l, r, t, b
LINES = (
    ("l", -PITCH_LENGTH / 2, True),
    ("r", PITCH_LENGTH / 2, True),
    ("t", -PITCH_WIDTH / 2, False),
    ("b", PITCH_WIDTH / 2, False),
)


def initial_position(side: str, unum: int) -> tuple[float, float]:
    """Where rcssserver puts a player at init: off the field at the top, 3 m apart."""
    x = 3.0 * unum
    return (-x if side == "l" else x, -37.0)


def visible_angle(view_width: str, synch_see: bool, normal: float = 90.0) -> float:
    """The view cone's full width in degrees (``Player::change_view``): half, once or twice
    server::visible_angle (``normal``, 90 by default) for narrow, normal and wide; synch-see
    widens narrow and normal to 60 and 120."""
    if synch_see:
        return {"narrow": 60.0, "normal": 120.0, "wide": 180.0}[view_width]
    return {"narrow": normal / 2, "normal": normal, "wide": normal * 2}[view_width]


def norm_deg(a: np.ndarray) -> np.ndarray:
    return (a + 180.0) % 360.0 - 180.0
