"""World-consistent connecting problems: walk the world, see each step by rcssserver's rules.

:func:`connect_world` localises the start and end problems (:mod:`sequences.connecting.world`), walks
from one world to the other by physically possible steps, and renders every step's see the
way rcssserver would send it to that observer: the flags, goals and lines where the field
puts them (:func:`fakeserver.bridge.view.see_from`: the view cone, the landmark distance
quantisation, whole-degree directions), the ball and players by the rules for moving objects
(``quantize_step`` 0.1; the view cone, or within ``visible_distance`` outside it as a close
object without identity; team names shown within ``team_far_length`` 40 m, uniform numbers,
body and head directions within ``unum_far_length`` 20 m; distance and direction changes
within ``*_vel_far_length`` 20 m, as ``QuantizeObservation::calcVel`` computes them), and a
body sense that follows (speed, speed direction, head angle, stamina).

rcssserver draws some of these at random between the far and too-far lengths; here the far
length decides, so a rendered see is one rcssserver can send, deterministically.
"""

from __future__ import annotations

import numpy as np

from sequences.cases.field import VISIBLE_DISTANCE, visible_angle
from sequences.cases.problem import Problem
from sequences.cases.scene import Scene, SeenObject
from sequences.connecting.world import Limits, Step, walk, world_of

from ..protocol.numbers import observed_changes, observed_distance
from .view import see_from

__all__ = ["render_step", "connect_world", "guess_synch_see", "TEAM_FAR", "UNUM_FAR", "VEL_FAR"]

TEAM_FAR = 40.0  # server::team_far_length
UNUM_FAR = 20.0  # server::unum_far_length
VEL_FAR = 20.0  # server::ball_vel_far_length, player_vel_far_length
MAX_OBSERVATION = 125.096


def guess_synch_see(*scenes: Scene) -> bool:
    """Whether the scenes were seen in synch-see mode: an object seen (not close) beyond the
    classic cone's half width for its view width, or a see at the cycle's start."""
    for s in scenes:
        half = visible_angle(s.body.view_width, False) / 2
        if any(
            not o.close and o.kind != "line" and abs(o.dir) > half + 0.5 for o in s.objects or ()
        ):
            return True
    return False


def _mover(
    o: SeenObject, d: float, a: float, rel, relv, body_rel: float | None, head_rel, version: int
) -> SeenObject:
    dist = round(observed_distance(d, 0.1), 6)
    direction = float(round(a)) if version >= 6 else float(int(a))
    dist_chg = dir_chg = None
    if d <= VEL_FAR:
        dchg, achg = observed_changes(rel, relv, d, dist)
        dist_chg, dir_chg = round(dchg, 6), round(achg, 6)
    if o.kind != "player":
        return SeenObject("ball", dist=dist, dir=direction, dist_chg=dist_chg, dir_chg=dir_chg)
    far = d > UNUM_FAR
    near = not far and version >= 4  # body and head directions shown
    return SeenObject(
        "player",
        team=None if d > TEAM_FAR else o.team,
        unum=None if far else o.unum,
        goalie=o.goalie and not far,
        dist=dist,
        dir=direction,
        dist_chg=dist_chg,
        dir_chg=dir_chg,
        body=None if not near or body_rel is None else float(round(body_rel)),
        head=None if not near or head_rel is None or version < 5 else float(round(head_rel)),
    )


def render_step(step: Step, version: int = 19, synch_see: bool = False) -> Scene:
    """The scene an observer in ``step`` is sent (see the module's rules)."""
    pose, sense = step.pose, step.sense
    landmarks = see_from(
        pose.x,
        pose.y,
        pose.body,
        pose.neck,
        version=version,
        view_width=sense.view_width,
        view_quality=sense.view_quality,
        synch_see=synch_see,
    )
    flags = [o for o in landmarks if o.kind != "line"]
    lines = [o for o in landmarks if o.kind == "line"]
    half = visible_angle(sense.view_width, synch_see) / 2
    movers: list[SeenObject] = []
    if len(step.objects):
        rel = step.xy - np.array([pose.x, pose.y])
        dist = np.hypot(rel[:, 0], rel[:, 1])
        ang = (np.degrees(np.arctan2(rel[:, 1], rel[:, 0])) - pose.head + 180.0) % 360.0 - 180.0
        relv = step.vel - np.array(step.v)
        in_view = (np.abs(ang) < half) & (dist < MAX_OBSERVATION)
        close = ~in_view & (dist <= VISIBLE_DISTANCE)
        balls, players = [], []
        for m in np.flatnonzero(in_view | close):
            o = step.objects[m]
            d, a = float(dist[m]), float(ang[m])
            if close[m]:
                seen = SeenObject(
                    o.kind,
                    close=True,
                    dist=round(observed_distance(d, 0.1), 6),
                    dir=float(round(a)),
                )
            else:
                body_rel = (
                    None
                    if np.isnan(step.body[m])
                    else (step.body[m] - pose.head + 180.0) % 360.0 - 180.0
                )
                seen = _mover(o, d, a, tuple(rel[m]), tuple(relv[m]), body_rel, o.head, version)
            (balls if o.kind == "ball" else players).append(seen)
        movers = balls + players
    return Scene(tuple(flags + movers + lines), step.sense)


def connect_world(
    start: Problem,
    end: Problem,
    alpha: float = 0.05,
    *,
    version: int = 19,
    limits: Limits | None = None,
    synch_see: bool | None = None,
) -> list[Problem] | None:
    """The connecting problems from ``start`` to ``end`` (role ``connecting``, without the
    end itself), every step a world the observer could be in; none when either problem has
    no see (a cycle without one shows no world to walk from or to: the expert meets the end
    as it would a first see); None when either cannot be localised (fewer than two flags
    with distances)."""
    if start.scene.objects is None or end.scene.objects is None:
        return []
    a, b = world_of(start.scene), world_of(end.scene)
    if a is None or b is None:
        return None
    if synch_see is None:
        synch_see = guess_synch_see(start.scene, end.scene)
    steps = walk(a, b, limits or Limits(alpha=alpha))
    out = []
    for st in steps:  # as Algorithm 1's: the end's time and play mode
        out.append(
            Problem(render_step(st, version, synch_see), end.time, end.play_mode, "connecting")
        )
    return out
