"""The closed-loop physics (:mod:`sequences.connecting.physics`) checked against recorded
games: from each cycle's state and the command the observed player sent in it, the next
cycle's sense_body and localised pose predicted, against what the recorded next cycle says
(``bench/physics.py`` prints the error distributions; ``docs/connectors.md`` has them).

A pair is two consecutive cases of an episode whose recorded clock ran one cycle between
them in play (``play_on``: elsewhere the referee moves players). What a cycle's state is
made of:

* the sense_body: speed and its direction relative to the head, the neck angle, stamina,
  effort and capacity; the recovery, which no sense_body says, as the cycles before show it
  (what came back of what was used);
* where the cycle has a see that localises (:func:`sequences.connecting.world.localise`):
  the position and the body direction on the field; else the head frame (position 0, head
  direction 0), where speed, stamina and neck are checked but no pose;
* the ball, where both cycles see it (:func:`sequences.connecting.world.world_of`), for the
  kicks.

Beside each prediction, the *hold* baseline: the next cycle as the run-in's open-loop steps
have it (:func:`sequences.connecting.runin.advance`: the speed, stamina and neck held, the
position moved on at the speed seen), so that the table says what the physics adds.
"""

from __future__ import annotations

import json

import attrs
import numpy as np

from ..cases.case import CaseBase
from ..connecting.physics import Ball, Body, BodyParams, commands_of, sensed, step
from ..connecting.world import localise, norm_deg, world_of

__all__ = ["PairErrors", "check_episode", "check_casebase", "summary"]


@attrs.frozen(eq=False)
class PairErrors:
    """Per pair (one row each), the predicted minus the recorded next cycle's value, by the
    physics and by holding the cycle's state (NaN where not known). ``action`` names the
    body command sent."""

    action: np.ndarray
    physics: dict
    hold: dict


_QUANTITIES = ("speed", "stamina", "head_angle", "effort", "position", "body", "ball")


def check_episode(episode, params: BodyParams | None = None) -> PairErrors:
    """The errors of every pair of consecutive play_on cycles of one episode."""
    params = params or BodyParams.from_game(_game(episode), episode.unum)
    cases = list(episode.cases)
    pairs = [
        (a, b)
        for a, b in zip(cases, cases[1:], strict=False)
        if a.play_mode == "play_on" and b.play_mode == "play_on" and b.time == a.time + 1
    ]
    n = len(pairs)
    if n == 0:
        empty = {q: np.zeros(0) for q in _QUANTITIES}
        return PairErrors(np.zeros(0, dtype=object), empty, dict(empty))
    poses = {id(c): localise(c.scene) if c.scene.objects is not None else None for ab in pairs for c in ab}
    cols = {k: np.full(n, np.nan) for k in ("x", "y", "body", "neck", "speed", "sdir", "stamina", "effort", "capacity")}
    for i, (a, _b) in enumerate(pairs):
        s = a.scene.body
        pose = poses[id(a)]
        neck = s.head_angle or 0.0
        cols["neck"][i] = neck
        cols["speed"][i] = s.speed
        cols["sdir"][i] = s.speed_dir or 0.0
        cols["stamina"][i] = s.stamina
        cols["effort"][i] = s.effort
        cols["capacity"][i] = s.capacity if s.capacity is not None else params.stamina_capacity
        if pose is not None:
            cols["x"][i], cols["y"][i], cols["body"][i] = pose.x, pose.y, pose.head - neck
    recovery = _recovery(cases, params)
    localised = ~np.isnan(cols["x"])
    x, y = np.nan_to_num(cols["x"]), np.nan_to_num(cols["y"])
    body = np.where(localised, cols["body"], -cols["neck"])  # the head frame where not localised
    head = body + cols["neck"]
    theta = np.radians(head + cols["sdir"])
    vx, vy = cols["speed"] * np.cos(theta), cols["speed"] * np.sin(theta)
    state = Body.of(
        x=x, y=y, vx=vx, vy=vy, body=body, neck=cols["neck"], stamina=cols["stamina"],
        effort=cols["effort"], capacity=cols["capacity"],
        recovery=np.array([recovery[a.index] for a, _b in pairs]),
    )
    ball, seen_next = _balls(pairs, poses)
    cmd = commands_of(a.action for a, _b in pairs)
    after, moved = step(state, cmd, params, ball)
    got = sensed(after)
    want = {
        "speed": np.array([b.scene.body.speed for _a, b in pairs]),
        "stamina": np.array([b.scene.body.stamina for _a, b in pairs]),
        "head_angle": np.array([b.scene.body.head_angle or 0.0 for _a, b in pairs]),
        "effort": np.array([b.scene.body.effort for _a, b in pairs]),
    }
    nxt = [poses[id(b)] for _a, b in pairs]
    both = localised & np.array([p is not None for p in nxt])
    bx = np.array([p.x if p is not None else np.nan for p in nxt])
    by = np.array([p.y if p is not None else np.nan for p in nxt])
    bbody = np.array([p.head - (b.scene.body.head_angle or 0.0) if p is not None else np.nan for p, (_a, b) in zip(nxt, pairs, strict=True)])
    physics = {q: got[q] - want[q] for q in ("speed", "stamina", "head_angle", "effort")}
    hold = {
        "speed": cols["speed"] - want["speed"],
        "stamina": cols["stamina"] - want["stamina"],
        "head_angle": cols["neck"] - want["head_angle"],
        "effort": cols["effort"] - want["effort"],
    }
    physics["position"] = np.where(both, np.hypot(after.x - bx, after.y - by), np.nan)
    physics["body"] = np.where(both, np.abs(norm_deg(after.body - bbody)), np.nan)
    # hold: moved on by the velocity seen, as the run-in's steps move the observer
    moved_x = x + vx / params.player_decay
    moved_y = y + vy / params.player_decay
    hold["position"] = np.where(both, np.hypot(moved_x - bx, moved_y - by), np.nan)
    hold["body"] = np.where(both, np.abs(norm_deg(body - bbody)), np.nan)
    physics["ball"] = np.where(~np.isnan(seen_next[:, 0]), np.hypot(moved.x - seen_next[:, 0], moved.y - seen_next[:, 1]), np.nan)
    rolled_x = ball.x + ball.vx
    rolled_y = ball.y + ball.vy
    hold["ball"] = np.where(~np.isnan(seen_next[:, 0]), np.hypot(rolled_x - seen_next[:, 0], rolled_y - seen_next[:, 1]), np.nan)
    return PairErrors(np.array([a.action.name for a, _b in pairs], dtype=object), physics, hold)


def _recovery(cases, params: BodyParams) -> dict:
    """The recovery (which no sense_body says) as the episode's cycles before each case show
    it, by case index: what came back from one cycle to the next over what was used and
    ``stamina_inc_max``, the last measurement before the case (1, the game's start value,
    before the first). A cycle is measured where its stamina was not full or held by the
    capacity, nor at a stop, where the referee may restore it."""
    out, last = {}, 1.0
    for a, b in zip(cases, cases[1:], strict=False):
        out[a.index] = last
        sa, sb = a.scene.body, b.scene.body
        if b.time != a.time + 1 or a.play_mode != "play_on":
            continue
        act = a.action
        power = float(act.args[0]) if act.name == "dash" and act.args else 0.0
        used = min(-2.0 * power if power < 0 else power, sa.stamina + params.extra_stamina)
        room = params.stamina_max - (sa.stamina - used)
        capacity = sb.capacity if sb.capacity is not None else params.stamina_capacity
        if room > params.stamina_inc_max + 1.0 and capacity > params.stamina_inc_max:
            r = (sb.stamina - sa.stamina + used) / params.stamina_inc_max
            if params.recover_min - 0.01 <= r <= 1.01:
                last = r
    if cases:
        out[cases[-1].index] = last
    return out


def _balls(pairs, poses):
    """Each pair's ball at the first cycle (field coordinates, its velocity) and where the
    next cycle sees it (NaN where either cycle does not see it or does not localise)."""
    n = len(pairs)
    start = np.full((n, 4), np.nan)
    seen = np.full((n, 2), np.nan)
    for i, (a, b) in enumerate(pairs):
        wa = world_of(a.scene, poses[id(a)]) if poses[id(a)] is not None else None
        wb = world_of(b.scene, poses[id(b)]) if poses[id(b)] is not None else None
        ka = _ball_index(wa)
        kb = _ball_index(wb)
        if ka is None or kb is None:
            continue
        start[i] = (*wa.xy[ka], *wa.vel[ka])
        seen[i] = wb.xy[kb]
    return Ball.of(*(np.nan_to_num(start[:, k], nan=1e6) for k in range(4))), seen


def _ball_index(world):
    if world is None:
        return None
    return next((m for m, o in enumerate(world.objects) if o.kind == "ball" and not o.close), None)


def check_casebase(cb: CaseBase) -> PairErrors:
    """Every episode's pairs, joined."""
    parts = [check_episode(e) for e in cb.episodes]
    return PairErrors(
        np.concatenate([p.action for p in parts]),
        {q: np.concatenate([p.physics[q] for p in parts]) for q in _QUANTITIES},
        {q: np.concatenate([p.hold[q] for p in parts]) for q in _QUANTITIES},
    )


def summary(errors: PairErrors, actions=None) -> dict:
    """Per quantity, for the physics and the hold: pairs, median and 90th/99th percentiles
    of the absolute error, the share within its tolerance; ``actions``: only the pairs whose
    command is one of these (the ball: kicks only, by default)."""
    # a quantum of what the sense_body says (its speed to 0.01, whole degrees: the state
    # predicted from holds that much of rounding already); a stamina point; the 0.5 m and 1.5
    # degrees the localisation itself scatters by
    tolerance = {"speed": 0.011, "stamina": 1.0, "head_angle": 1.0, "effort": 1e-6, "position": 0.5, "body": 1.5, "ball": 0.5}
    out = {}
    for q in _QUANTITIES:
        keep = np.ones(len(errors.action), dtype=bool)
        if actions is not None:
            keep &= np.isin(errors.action, list(actions))
        elif q == "ball":
            keep &= errors.action == "kick"
        row = {}
        for name, table in (("physics", errors.physics), ("hold", errors.hold)):
            e = np.abs(table[q][keep])
            e = e[~np.isnan(e)]
            row[name] = {
                "pairs": int(e.size),
                "median": float(np.median(e)) if e.size else None,
                "p90": float(np.percentile(e, 90)) if e.size else None,
                "p99": float(np.percentile(e, 99)) if e.size else None,
                "within": float((e <= tolerance[q]).mean()) if e.size else None,
            }
        row["tolerance"] = tolerance[q]
        out[q] = row
    return out


def _game(episode):
    return json.loads(episode.game) if episode.game else None
