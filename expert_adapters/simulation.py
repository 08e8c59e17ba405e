"""A stub policy observed in a small simulated game: a case base the package makes itself.

The paper's expert was observed in real games; its known answers are what it did. For the
stub agents the same holds when they are observed playing: :func:`observed_game` runs a
policy in a small world (one player, one ball, the field's flags rendered by rcssserver's
rules, a ball that others kick away from time to time) and records every cycle as a case,
the scene as the wire shows it and the action the policy took. Presenting those cases
through the daemon to the same policy as a stub agent must then draw those actions in
original order; other orders test how much its answers depend on what it saw before.

The world is deliberately simple (no stamina, no inertia; a dash of power P moves the
player P/100 m, as the memory policy's own dead reckoning assumes; the ball decays by
rcssserver's ``ball_decay``). Deterministic for a seed.
"""

from __future__ import annotations

import math

import numpy as np

from fakeserver.bridge.render import wire_scene
from fakeserver.bridge.view import see_from
from sequences.cases.case import Case, CaseBase, Episode
from sequences.cases.scene import BodySense, Scene, SeenObject

from .policies import make_policy

__all__ = ["observed_game", "observed_case_base"]

BALL_DECAY = 0.94
HALF_ANGLE = 30.0  # narrow view, synch see: 60 degrees
VISIBLE_DISTANCE = 3.0
FIELD_X, FIELD_Y = 52.5, 34.0


def _norm(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _ball_seen(x, y, body, bx, by, prev: tuple[float, float] | None) -> SeenObject | None:
    dx, dy = bx - x, by - y
    d = math.hypot(dx, dy)
    a = _norm(math.degrees(math.atan2(dy, dx)) - body)
    if abs(a) >= HALF_ANGLE and d >= VISIBLE_DISTANCE:
        return None
    if abs(a) >= HALF_ANGLE:  # felt, not seen: no direction changes
        return SeenObject("ball", close=True, dist=round(d, 1), dir=float(round(a)))
    chg = (0.0, 0.0) if prev is None else (round(d - prev[0], 1), float(round(a - prev[1])))
    return SeenObject(
        "ball", dist=round(d, 1), dir=float(round(a)), dist_chg=chg[0], dir_chg=chg[1]
    )


#: the observed player's number (the slot the simulated stub plays)
OBSERVED_UNUM = 7


def observed_game(
    policy: str = "memory",
    cycles: int = 600,
    seed: int = 0,
    episode_id: str | None = None,
    version: int = 19,
) -> Episode:
    """``cycles`` cases of ``policy`` playing alone against a ball kicked about by others."""
    rng = np.random.default_rng(seed)
    agent = make_policy(policy, "l", OBSERVED_UNUM)
    agent.reset()
    x, y, body = (
        float(rng.uniform(-30, 0)),
        float(rng.uniform(-20, 20)),
        float(rng.uniform(-180, 180)),
    )
    bx, by = x + 8.0, y + 2.0
    vx = vy = 0.0
    next_kick = int(rng.integers(20, 60))
    prev_ball = None
    cases = []
    eid = episode_id or f"sim-{policy}-{seed}"
    for t in range(cycles):
        if t == next_kick:  # someone else kicks the ball somewhere near
            d, a = rng.uniform(6.0, 30.0), rng.uniform(-180.0, 180.0)
            tx = float(np.clip(x + d * math.cos(math.radians(a)), -FIELD_X, FIELD_X))
            ty = float(np.clip(y + d * math.sin(math.radians(a)), -FIELD_Y, FIELD_Y))
            speed = math.hypot(tx - bx, ty - by) * (1 - BALL_DECAY)  # comes to rest at the target
            heading = math.atan2(ty - by, tx - bx)
            vx, vy = speed * math.cos(heading), speed * math.sin(heading)
            next_kick = t + int(rng.integers(10, 30))
        objects = list(see_from(x, y, body, version=version, synch_see=True, view_width="narrow"))
        ball = _ball_seen(x, y, body, bx, by, prev_ball)
        prev_ball = None if ball is None or ball.dir_chg is None else (ball.dist, ball.dir)
        flags = [o for o in objects if o.kind != "line"]
        lines = [o for o in objects if o.kind == "line"]
        scene = Scene(
            tuple(flags + ([ball] if ball else []) + lines),
            BodySense(view_width="narrow", capacity=130600.0, speed=0.0, head_angle=0.0),
        )
        scene = wire_scene(scene, version)
        action = agent.act(scene)
        cases.append(Case(scene, action, 1 + t, eid, t))
        # the world moves
        if action.name == "turn":
            body = _norm(body + action.args[0])
        elif action.name == "dash":
            step = action.args[0] / 100.0
            x = float(np.clip(x + step * math.cos(math.radians(body)), -FIELD_X, FIELD_X))
            y = float(np.clip(y + step * math.sin(math.radians(body)), -FIELD_Y, FIELD_Y))
        elif action.name == "kick" and math.hypot(bx - x, by - y) <= 1.0:
            power, direction = action.args
            speed = power / 100.0 * 1.5
            heading = math.radians(body + direction)
            vx, vy = speed * math.cos(heading), speed * math.sin(heading)
        bx = float(np.clip(bx + vx, -FIELD_X, FIELD_X))
        by = float(np.clip(by + vy, -FIELD_Y, FIELD_Y))
        vx, vy = vx * BALL_DECAY, vy * BALL_DECAY
    return Episode(
        eid,
        tuple(cases),
        team="Stub",
        side="l",
        unum=OBSERVED_UNUM,
        version=version,
        source=f"simulated:{policy}:{seed}",
    )


def observed_case_base(
    policy: str = "memory", episodes: int = 2, cycles: int = 600, seed: int = 0
) -> CaseBase:
    """``episodes`` simulated games of ``policy`` (seeds ``seed``, ``seed + 1``, ...)."""
    return CaseBase(tuple(observed_game(policy, cycles, seed + k) for k in range(episodes)))
