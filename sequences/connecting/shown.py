"""What an expert is shown, placed on the field: one frame a presented problem.

The fake server has no shared world: each expert is shown the problems of its own sequence.
For people watching (a game log, a monitor) each problem is localised as the world
connectors do (:func:`sequences.connecting.world.world_of`; here for a batch of problems at once, which
the tests check against it): the observer at its pose, the ball and the
seen players placed by team and number. A player of the observer's team name is on its side,
another team's on the other; a player seen without a number takes the first number free on
its side that cycle (as a monitor must show a number); a player seen without a team is not
placed. Objects not seen in a cycle stay where they were last placed for ``keep`` cycles (so
that a narrow view does not make the field blink), then go. A problem whose observer cannot
be localised keeps the last frame's placements, aged by one.

Coordinates are the observer's own, as its see gives them (its team attacks +x); a frame for
the right side is mirrored to the field's (x, y and directions turned by 180 degrees), as
rcssserver's monitors and game logs show both teams.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from ..cases.problem import Problem
from .world import landmark_xy

__all__ = ["Placed", "Frame", "ShownWorld", "worlds"]


@attrs.frozen(slots=True)
class Placed:
    """A ball or player on the field; ``age``: cycles since it was last seen (0: seen)."""

    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    body: float = 0.0  # degrees, field directions (y down, clockwise, as rcssserver)
    neck: float = 0.0
    side: str | None = None  # "l" / "r" for players
    unum: int | None = None
    goalie: bool = False
    age: int = 0


@attrs.frozen(slots=True)
class Frame:
    """One presented problem on the field: the observer (None until it is localised), the
    ball (None when not placed) and the other players, in field coordinates."""

    observer: Placed | None
    ball: Placed | None
    players: tuple[Placed, ...]
    play_mode: str | None = None
    opponent: str | None = None  # the other team's name, where a see said it


def _norm(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


@attrs.define
class ShownWorld:
    """The frames of one expert's presented problems, in order (:meth:`step`)."""

    side: str  # the side the expert plays on now: "l" or "r"
    unum: int
    team: str | None = None  # the observer's team name in the problems' sees
    keep: int = 3
    _observer: tuple | None = None
    _ball: tuple | None = None
    _players: dict = attrs.Factory(dict)  # (side, unum) -> tuple, own coordinates
    _opponent: str | None = None
    _mode: str | None = None

    def step(self, problem: Problem) -> Frame:
        """The frame of the next presented problem (a batch of one: :func:`worlds`)."""
        return self.track(problem.play_mode, *worlds([problem])[0])

    def track(self, mode: str, observer, movers) -> Frame:
        """The next frame from a problem's world: ``observer`` (x, y, body, neck, vx, vy)
        or None where it could not be localised; ``movers`` (seen object, x, y, vx, vy,
        body or NaN) for its balls and players (:func:`worlds` makes both for many
        problems at once). Held as plain tuples (x, y, vx, vy, body, neck, side, unum,
        goalie, age), made into :class:`Placed` for the frame only."""
        self._mode = mode
        keep = self.keep
        b = self._ball
        self._ball = None if b is None or b[9] >= keep else (*b[:9], b[9] + 1)
        self._players = {k: (*p[:9], p[9] + 1) for k, p in self._players.items() if p[9] < keep}
        if observer is None:
            if self._observer is not None:
                o = self._observer
                self._observer = (*o[:9], o[9] + 1)
            return self._frame(())
        x, y, body, neck, vx, vy = observer
        self._observer = (x, y, vx, vy, _norm(body), neck, "l", self.unum, False, 0)
        team = self.team
        unnumbered = []
        for o, x, y, vx, vy, body in movers:
            if o.kind == "ball":
                self._ball = (x, y, vx, vy, 0.0, 0.0, None, None, False, 0)
                continue
            if o.team is None:
                continue
            if team is not None and o.team != team:
                self._opponent = o.team
            side = "l" if team is None or o.team == team else "r"
            p = (x, y, vx, vy, 0.0 if body != body else _norm(body), 0.0, side, o.unum, o.goalie, 0)
            if o.unum is None:
                unnumbered.append(p)
            elif (side, o.unum) != ("l", self.unum):
                self._players[(side, o.unum)] = p
        fresh = []  # unnumbered players: this cycle only
        if unnumbered:
            used = {"l": {self.unum}, "r": set()}
            for side, unum in self._players:
                used[side].add(unum)
            for p in unnumbered:
                free = next((n for n in range(1, 12) if n not in used[p[6]]), None)
                if free is not None:
                    used[p[6]].add(free)
                    fresh.append((*p[:7], free, *p[8:]))
        return self._frame(fresh)

    def _frame(self, fresh: list) -> Frame:
        rows = sorted((*self._players.values(), *fresh), key=lambda p: (p[6], p[7]))
        # own coordinates: the observer's team is "l" here; on the right, the field's
        place = _placed if self.side == "l" else _placed_mirrored
        obs, ball = self._observer, self._ball
        return Frame(
            None if obs is None else place(obs),
            None if ball is None else place(ball),
            tuple(place(p) for p in rows),
            self._mode,
            self._opponent,
        )


_OTHER = {"l": "r", "r": "l", None: None}


def _placed(p: tuple) -> Placed:
    return Placed(*p)


def _placed_mirrored(p: tuple) -> Placed:
    x, y, vx, vy, body, neck, side, unum, goalie, age = p
    return Placed(-x, -y, -vx, -vy, _norm(body + 180.0), neck, _OTHER[side], unum, goalie, age)


def worlds(problems) -> list[tuple]:
    """For each problem, ``(observer, movers)`` as :meth:`ShownWorld.track` takes them: the
    poses of all the problems localised at once (the weighted fit of
    :func:`sequences.connecting.world.localise`, one group per problem), then the seen balls and
    players placed from them, all with numpy over the whole batch."""
    flags, movers = [], []  # (problem, field x, field y, dist, dir) / (problem, object)
    for n, pr in enumerate(problems):
        for o in pr.scene.objects or ():
            if o.dist is None:
                continue
            if o.kind in ("ball", "player"):
                movers.append((n, o))
            elif (xy := landmark_xy(o)) is not None:
                flags.append((n, xy[0], xy[1], o.dist, o.dir))
    count = len(problems)
    pose = np.full((count, 3), np.nan)  # x, y, head
    if flags:
        g = np.array([f[0] for f in flags])
        arr = np.array([f[1:] for f in flags], dtype=float)
        f, d, a = arr[:, :2], arr[:, 2], np.radians(arr[:, 3])
        q = np.stack([d * np.cos(a), d * np.sin(a)], axis=1)
        sigma = np.hypot(0.006 * d + 0.05, d * math.radians(0.5))
        w = 1.0 / sigma**2
        sw = np.bincount(g, w, count)
        n_flags = np.bincount(g, minlength=count)
        ok = n_flags >= 2
        safe = np.where(sw > 0, sw, 1.0)
        fc = np.stack([np.bincount(g, w * f[:, k], count) for k in (0, 1)], axis=1) / safe[:, None]
        qc = np.stack([np.bincount(g, w * q[:, k], count) for k in (0, 1)], axis=1) / safe[:, None]
        fr, qr = f - fc[g], q - qc[g]
        cross = np.bincount(g, w * (qr[:, 0] * fr[:, 1] - qr[:, 1] * fr[:, 0]), count)
        dot = np.bincount(g, w * (qr * fr).sum(1), count)
        h = np.arctan2(cross, dot)
        c, s = np.cos(h), np.sin(h)
        px = fc[:, 0] - (c * qc[:, 0] - s * qc[:, 1])
        py = fc[:, 1] - (s * qc[:, 0] + c * qc[:, 1])
        pose[ok] = np.stack([px, py, np.degrees(h)], axis=1)[ok]
    neck = np.array([pr.scene.body.head_angle or 0.0 for pr in problems])
    speed = np.array([pr.scene.body.speed or 0.0 for pr in problems])
    sdir = np.array([pr.scene.body.speed_dir or 0.0 for pr in problems])
    head = (pose[:, 2] + 180.0) % 360.0 - 180.0
    vdir = np.radians(head + sdir)
    vself = np.stack([speed * np.cos(vdir), speed * np.sin(vdir)], axis=1)
    placed = [[] for _ in range(count)]
    if movers:
        g = np.array([m[0] for m in movers])
        objs = [m[1] for m in movers]
        d = np.array([o.dist for o in objs])
        ang = np.radians(head[g] + np.array([o.dir for o in objs]))
        e = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        t = np.stack([-np.sin(ang), np.cos(ang)], axis=1)
        xy = pose[g, :2] + d[:, None] * e
        dchg = np.array([o.dist_chg if o.dist_chg is not None else 0.0 for o in objs])
        achg = np.array([o.dir_chg if o.dir_chg is not None else 0.0 for o in objs])
        vel = dchg[:, None] * e + (np.radians(achg) * d)[:, None] * t + vself[g]
        body = head[g] + np.array([o.body if o.body is not None else np.nan for o in objs])
        rows = np.column_stack([xy, vel, body]).tolist()
        for n, o, r in zip(g.tolist(), objs, rows, strict=True):
            placed[n].append((o, *r))
    out = []
    for n in range(count):
        if np.isnan(pose[n, 0]):
            out.append((None, ()))
            continue
        body = (head[n] - neck[n] + 180.0) % 360.0 - 180.0
        observer = (float(pose[n, 0]), float(pose[n, 1]), float(body), float(neck[n]),
                    float(vself[n, 0]), float(vself[n, 1]))  # fmt: skip
        out.append((observer, tuple(placed[n])))
    return out
