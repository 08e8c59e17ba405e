"""Closed-loop connecting steps: the observer moved by the expert's own commands.

A connecting sequence made in advance shows every step from where its plan puts the
observer; an expert that dashes or turns on its way sees a world that ignores it (its body
sense says it ran, its next see says it stood), which a world-model expert such as
helios-base or ORCA (which moves its world by its own commands between sees) cannot
follow. A closed-loop step carries its world instead (:class:`~sequences.cases.problem.WorldScript`:
the ball and the other players on their planned course, in field coordinates), and the
daemon shows it from the observer the expert moved:

* :func:`begin`: the loop's first step: the observer where the plan puts it, its body sense
  the step's (stamina, effort, capacity);
* :func:`after`: each next step: the observer moved by the commands the expert sent in the
  cycle before (its first body command and turn_neck, as rcssserver ran them) by the
  game's physics (:mod:`sequences.connecting.physics`); the ball kicked where the expert's
  kick reached it (from then on it rolls by the physics, not on its planned course);
* :func:`view`: the step as it is shown: the loop's observer, with its body sense (speed and
  its direction, head angle, stamina), the ball and the players of the step's world;
* :func:`offset`: how far the loop's observer stands from a pose (the plan's, or at the
  target the recorded one).

The ball's planned course is the target's rewound by the game's rules
(:mod:`sequences.connecting.runin`), so an expert that does not kick meets the target's ball;
its own pose is wherever its commands took it.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from ..cases.problem import Action, WorldScript
from ..cases.scene import BodySense
from .physics import Ball, Body, BodyParams, commands_of, kickable, sensed, step
from .world import Pose, Step

__all__ = ["Loop", "script_of", "step_of", "begin", "after", "view", "offset"]


def script_of(st: Step) -> WorldScript:
    """A planned step as the world a closed-loop step carries."""
    body = tuple(None if b != b else float(b) for b in np.asarray(st.body, dtype=float))
    return WorldScript(
        (float(st.pose.x), float(st.pose.y), float(st.pose.head), float(st.pose.neck)),
        (float(st.v[0]), float(st.v[1])),
        tuple(st.objects),
        tuple((float(x), float(y)) for x, y in np.asarray(st.xy, dtype=float).reshape(-1, 2)),
        tuple((float(x), float(y)) for x, y in np.asarray(st.vel, dtype=float).reshape(-1, 2)),
        body,
    )


def step_of(script: WorldScript, sense: BodySense) -> Step:
    """A world script as the step it plans (its observer where the plan puts it)."""
    x, y, head, neck = script.pose
    return Step(
        Pose(x, y, head, neck),
        tuple(script.v),
        tuple(script.objects),
        np.array(script.xy, dtype=float).reshape(-1, 2),
        np.array(script.vel, dtype=float).reshape(-1, 2),
        np.array([math.nan if b is None else b for b in script.body], dtype=float),
        sense,
    )


@attrs.frozen(eq=False)
class Loop:
    """A closed loop's state: the observer (one row of :class:`~.physics.Body`), the ball
    once the expert kicked it (None while it keeps to its planned course), and how many
    steps it has run."""

    body: Body
    ball: Ball | None = None
    steps: int = 0
    kicks: int = 0


def begin(script: WorldScript, sense: BodySense, params: BodyParams) -> Loop:
    """The loop at its first step: the observer where the plan puts it, moving as planned,
    with the step's body sense (stamina, effort and capacity)."""
    x, y, head, neck = script.pose
    body = Body.of(
        x=x, y=y, vx=script.v[0], vy=script.v[1], body=head - neck, neck=neck,
        stamina=sense.stamina, effort=sense.effort,
        capacity=sense.capacity if sense.capacity is not None else params.stamina_capacity,
    )
    return Loop(body)


def after(loop: Loop, action: Action | None, before: WorldScript, params: BodyParams) -> Loop:
    """The loop a cycle on: the observer moved by ``action`` (the body command rcssserver
    ran in the cycle, with the cycle's turn_neck among its others; None: nothing); the ball
    kicked where the kick reached it (the ball of ``before``, the step the cycle showed,
    while it keeps to its course), else rolled on where it was kicked before."""
    cmd = commands_of([action])
    ball = loop.ball
    kicks = loop.kicks
    if ball is None and action is not None and action.name == "kick":
        k = _ball_of(before)
        if k is not None:
            planned = Ball.of(before.xy[k][0], before.xy[k][1], before.vel[k][0], before.vel[k][1])
            if bool(kickable(loop.body, planned, params)):
                ball = planned  # from now on the loop's: the kick sends it off its course
                kicks += 1
    moved, rolled = step(loop.body, cmd, params, ball)
    return Loop(moved, rolled, loop.steps + 1, kicks)


def view(loop: Loop, script: WorldScript, sense: BodySense, pull: float = 0.0) -> Step:
    """The step as the loop shows it: its observer (pose, velocity, body sense), the ball
    and the players of ``script`` (the ball the loop's where the expert kicked it).
    ``pull``: the observer is shown that share of the way from the loop's place and body
    direction to the plan's (0: where the commands took it; its motion and body sense are
    the loop's either way), so that a loop can arrive where the target was recorded."""
    b = loop.body
    x, y = _one(b.x), _one(b.y)
    neck = _one(b.neck)
    body = _one(b.body)
    if pull:
        px, py, phead, pneck = script.pose
        x, y = x + pull * (px - x), y + pull * (py - y)
        turn = ((phead - pneck) - body + 180.0) % 360.0 - 180.0
        body = body + pull * turn
    head = (body + neck + 180.0) % 360.0 - 180.0
    st = step_of(script, sense)
    if loop.ball is not None:
        k = _ball_of(script)
        if k is not None:
            st.xy[k] = (_one(loop.ball.x), _one(loop.ball.y))
            st.vel[k] = (_one(loop.ball.vx), _one(loop.ball.vy))
    s = sensed(b)
    shown = attrs.evolve(
        sense,
        stamina=round(_one(s["stamina"]), 2),
        effort=_one(s["effort"]),
        capacity=None if sense.capacity is None else _one(s["capacity"]),
        speed=_one(s["speed"]),
        speed_dir=None if sense.speed_dir is None else _one(s["speed_dir"]),
        head_angle=None if sense.head_angle is None else _one(s["head_angle"]),
    )
    return Step(Pose(x, y, head, neck), (_one(b.vx), _one(b.vy)), st.objects, st.xy, st.vel, st.body, shown)


def offset(loop: Loop, x: float, y: float) -> float:
    """How far (m) the loop's observer stands from (x, y)."""
    return float(math.hypot(_one(loop.body.x) - x, _one(loop.body.y) - y))


def _one(a) -> float:
    """A one-row state's value as a float."""
    return float(np.asarray(a, dtype=float).reshape(-1)[0])


def _ball_of(script: WorldScript) -> int | None:
    return next((m for m, o in enumerate(script.objects) if o.kind == "ball"), None)
