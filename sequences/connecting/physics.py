"""The observer's body and the ball moved by the agent's own commands, by rcssserver 19's
rules (``player.cpp``, ``leg.cpp``, ``object.cpp``): what a closed-loop connecting step
(:mod:`sequences.connecting.closed`) shows the expert after its dash, turn, turn_neck or
kick, and what ``bench/physics.py`` checks against recorded games.

In a cycle, rcssserver runs the commands as they come, then moves every object, then
updates the stamina:

* ``turn(moment)``: the body turns by ``moment / (1 + inertia_moment * speed)``, the moment
  within ``[minmoment, maxmoment]``, the speed the one the cycle began with (the sense_body's);
* ``turn_neck(moment)``: the neck angle moves by the moment (within ``[minneckmoment,
  maxneckmoment]``) and stays within ``[minneckang, maxneckang]``; with any body command;
* ``dash(power[, dir])``: the power within ``[mindashpower, maxdashpower]``, the direction
  within ``[mindashangle, maxdashangle]`` in steps of ``dash_angle_step``; the stamina it
  costs, ``power`` forwards and ``-2 power`` backwards (at most the stamina and the player
  type's extra stamina), taken at once; an acceleration of ``effort * power * dir_rate *
  dash_power_rate`` along the body turned by the direction (``dir_rate`` 1 straight on,
  ``side_dash_rate`` at 90 degrees, ``back_dash_rate`` behind), backwards for a negative
  power, divided by ``slowness_on_top_for_*`` in the field's top half;
* ``kick(power, dir)``: where the ball is within ``player_size + ball_size +
  kickable_margin``, an acceleration of the ball of ``power * kick_power_rate * (1 - 0.25
  dir_diff / 180 - 0.25 dist_ball / kickable_margin)`` along the body turned by the
  direction (``dir_diff`` the ball's angle off the body, ``dist_ball`` the gap between the
  two);
* then each object: the acceleration held to its ``*_accel_max``, the velocity to its
  ``*_speed_max``, ``pos += vel``, ``vel *= decay`` (the velocity a sense_body or a see
  reports is this one, after the decay);
* then the stamina: the recovery and the effort fall where the stamina is low and the effort
  rises where it is high again; ``recovery * stamina_inc_max`` comes back, no more than the
  capacity left (v13+).

The game's noise (``player_rand``, ``ball_rand``, ``kick_rand``: up to 10% of a speed, in a
random direction) is not drawn: a step is its expected value. Collisions, posts and wind
are not modelled.

Everything works on arrays (one row per state), so that the same code moves one observer
in the daemon and checks thousands of recorded cycles at once.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from ..cases.problem import Action
from .world import norm_deg, player_types

__all__ = ["BodyParams", "Body", "Ball", "Commands", "commands_of", "step", "sensed", "kickable"]


@attrs.frozen
class BodyParams:
    """What the step needs of the game and of the observer's player type (rcssserver 19's
    defaults; :meth:`from_game`: an observed game's)."""

    # the player type's
    dash_power_rate: float = 0.006
    player_decay: float = 0.4
    player_speed_max: float = 1.05
    inertia_moment: float = 5.0
    kickable_margin: float = 0.7
    kick_power_rate: float = 0.027
    player_size: float = 0.3
    stamina_inc_max: float = 45.0
    extra_stamina: float = 0.0
    effort_max: float = 1.0
    effort_min: float = 0.6
    # the server's
    player_accel_max: float = 1.0
    ball_size: float = 0.085
    ball_decay: float = 0.94
    ball_speed_max: float = 3.0
    ball_accel_max: float = 2.7
    side_dash_rate: float = 0.4
    back_dash_rate: float = 0.7
    min_dash_power: float = 0.0  # rcssserver 19: no back dash by default
    max_dash_power: float = 100.0
    min_dash_angle: float = -180.0
    max_dash_angle: float = 180.0
    dash_angle_step: float = 1.0
    min_moment: float = -180.0
    max_moment: float = 180.0
    min_neck_angle: float = -90.0
    max_neck_angle: float = 90.0
    min_neck_moment: float = -180.0
    max_neck_moment: float = 180.0
    min_power: float = -100.0
    max_power: float = 100.0
    stamina_max: float = 8000.0
    stamina_capacity: float = 130600.0
    recover_dec_thr: float = 0.3
    recover_dec: float = 0.002
    recover_min: float = 0.5
    effort_dec_thr: float = 0.3
    effort_dec: float = 0.005
    effort_inc_thr: float = 0.6
    effort_inc: float = 0.01
    slowness_on_top_for_left_team: float = 1.0
    slowness_on_top_for_right_team: float = 1.0

    #: server parameter names where they differ from the field's
    SERVER_NAMES = {
        "min_moment": "minmoment",
        "max_moment": "maxmoment",
        "min_neck_angle": "minneckang",
        "max_neck_angle": "maxneckang",
        "min_neck_moment": "minneckmoment",
        "max_neck_moment": "maxneckmoment",
        "min_power": "minpower",
        "max_power": "maxpower",
        "min_dash_power": "min_dash_power",
        "max_dash_power": "max_dash_power",
    }
    TYPE_FIELDS = (
        "dash_power_rate",
        "player_decay",
        "player_speed_max",
        "inertia_moment",
        "kickable_margin",
        "kick_power_rate",
        "player_size",
        "stamina_inc_max",
        "extra_stamina",
        "effort_max",
        "effort_min",
    )

    @classmethod
    def from_game(cls, game: dict | None, unum: int | None = None) -> BodyParams:
        """The parameters of an observed game's setup (a sequence header's ``game``): the
        server's, and the observer's player type's (its last ``change_player_type``; the
        server's defaults for type 0 where the setup lists no types)."""
        game = game or {}
        sp = game.get("server_params") or {}
        kw = {}
        for field in attrs.fields(cls):
            if field.name in cls.TYPE_FIELDS:
                continue
            name = cls.SERVER_NAMES.get(field.name, field.name)
            if name in sp:
                kw[field.name] = float(sp[name])
        # type 0 is the server's default player
        for name in ("player_decay", "player_speed_max", "inertia_moment", "kickable_margin",
                     "kick_power_rate", "player_size", "dash_power_rate", "stamina_inc_max",
                     "effort_max", "effort_min"):
            key = {"effort_max": "effort_init"}.get(name, name)
            if key in sp:
                kw[name] = float(sp[key])
        types, own = player_types(game, unum)
        for name, value in (types.get(own) or {}).items():
            if name in cls.TYPE_FIELDS:
                kw[name] = float(value)
        return cls(**kw)

    @property
    def kickable_area(self) -> float:
        return self.player_size + self.ball_size + self.kickable_margin


@attrs.frozen(eq=False)
class Body:
    """Observers' states, one row each (arrays of one shape): position and velocity on the
    field (the velocity as the last step left it, after its decay: what the sense_body
    reports), body and neck angles (degrees, the body's on the field, the neck's relative
    to it), and the stamina model."""

    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    body: np.ndarray
    neck: np.ndarray
    stamina: np.ndarray
    effort: np.ndarray
    recovery: np.ndarray
    capacity: np.ndarray

    @classmethod
    def of(cls, **values) -> Body:
        """A state from scalars or arrays (broadcast to one shape; ``recovery`` 1 and
        ``capacity`` the game's full one where not given)."""
        values.setdefault("recovery", 1.0)
        values.setdefault("capacity", 130600.0)  # rcssserver 19's stamina_capacity
        names = [f.name for f in attrs.fields(cls)]
        arrays = np.broadcast_arrays(*(np.asarray(values[n], dtype=float) for n in names))
        return cls(*(np.array(a, dtype=float) for a in arrays))

    @property
    def head(self) -> np.ndarray:
        return norm_deg(self.body + self.neck)

    @property
    def speed(self) -> np.ndarray:
        return np.hypot(self.vx, self.vy)


@attrs.frozen(eq=False)
class Ball:
    """Balls' states, one row each: position and velocity (after the step's decay)."""

    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray

    @classmethod
    def of(cls, x, y, vx=0.0, vy=0.0) -> Ball:
        arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (x, y, vx, vy)))
        return cls(*(np.array(a, dtype=float) for a in arrays))


@attrs.frozen(eq=False)
class Commands:
    """One cycle's commands of each row: NaN where a command was not sent (``dash_dir`` 0
    for a dash without one; ``neck`` 0 for no turn_neck)."""

    dash_power: np.ndarray
    dash_dir: np.ndarray
    turn: np.ndarray
    neck: np.ndarray
    kick_power: np.ndarray
    kick_dir: np.ndarray


def commands_of(actions) -> Commands:
    """The commands of :class:`~sequences.cases.problem.Action` values (their body command,
    and a ``turn_neck`` among the others), one row each."""
    rows = []
    for a in actions:
        a = a if a is not None else Action()
        dash = turn = kick = (math.nan, math.nan)
        if a.name == "dash":
            dash = (float(a.args[0]), float(a.args[1]) if len(a.args) >= 2 else 0.0)
        elif a.name == "turn":
            turn = (float(a.args[0]), math.nan)
        elif a.name == "kick":
            kick = (float(a.args[0]), float(a.args[1]))
        neck = next((float(args[0]) for name, args in a.others if name == "turn_neck" and args), 0.0)
        rows.append((*dash, turn[0], neck, *kick))
    m = np.array(rows, dtype=float).reshape(-1, 6)
    return Commands(*(m[:, k] for k in range(6)))


def kickable(body: Body, ball: Ball, p: BodyParams) -> np.ndarray:
    """Whether each row's ball is within its player's kickable area."""
    return np.hypot(ball.x - body.x, ball.y - body.y) <= p.kickable_area


def step(body: Body, cmd: Commands, p: BodyParams, ball: Ball | None = None) -> tuple[Body, Ball | None]:
    """One cycle (the module's rules): each row's state after its commands, the move and the
    stamina update; and the ball's, where given (kicked where a kick was sent and the ball
    was kickable; rolling on otherwise)."""
    speed = body.speed
    # turn: by the speed the cycle began with
    moment = np.clip(cmd.turn, p.min_moment, p.max_moment)
    turned = norm_deg(body.body + moment / (1.0 + p.inertia_moment * speed))
    angle = np.where(np.isnan(cmd.turn), body.body, turned)
    # turn_neck, with any body command
    neck_moment = np.clip(np.nan_to_num(cmd.neck), p.min_neck_moment, p.max_neck_moment)
    neck = np.clip(body.neck + neck_moment, p.min_neck_angle, p.max_neck_angle)
    # dash: the stamina at once, the acceleration along the body committed
    dashing = ~np.isnan(cmd.dash_power)
    power = np.clip(np.nan_to_num(cmd.dash_power), p.min_dash_power, p.max_dash_power)
    ddir = np.clip(np.nan_to_num(cmd.dash_dir), p.min_dash_angle, p.max_dash_angle)
    if p.dash_angle_step > 1e-10:
        ddir = p.dash_angle_step * np.rint(ddir / p.dash_angle_step)
    back = power < 0.0
    consumed = np.where(back, -2.0 * power, power)
    consumed = np.minimum(consumed, body.stamina + p.extra_stamina)
    consumed = np.where(dashing & (consumed >= 1e-5), consumed, 0.0)
    used = np.where(back, -consumed / 2.0, consumed)
    a = np.abs(ddir)
    dir_rate = np.where(
        a > 90.0,
        p.back_dash_rate - (p.back_dash_rate - p.side_dash_rate) * (1.0 - (a - 90.0) / 90.0),
        p.side_dash_rate + (1.0 - p.side_dash_rate) * (1.0 - a / 90.0),
    )
    dir_rate = np.clip(dir_rate, 0.0, 1.0)
    magnitude = np.abs(body.effort * used * dir_rate * p.dash_power_rate)
    # the field's top half (y < 0) is slower where the server says so (1: no difference)
    magnitude = np.where(body.y < 0.0, magnitude / p.slowness_on_top_for_left_team, magnitude)
    theta = np.radians(body.body + ddir)
    sign = np.where(used < 0.0, -1.0, 1.0)
    ax, ay = sign * magnitude * np.cos(theta), sign * magnitude * np.sin(theta)
    stamina = np.maximum(0.0, body.stamina - consumed)
    # the move
    vx, vy = _accelerated(body.vx, body.vy, ax, ay, p.player_accel_max, p.player_speed_max)
    x, y = body.x + vx, body.y + vy
    vx, vy = vx * p.player_decay, vy * p.player_decay
    # the stamina update
    stamina, effort, recovery, capacity = _stamina(stamina, body.effort, body.recovery, body.capacity, p)
    after = Body(x, y, vx, vy, angle, neck, stamina, effort, recovery, capacity)
    if ball is None:
        return after, None
    # kick: from the state the cycle began with (the body committed, before any turn)
    kicking = ~np.isnan(cmd.kick_power) & kickable(body, ball, p)
    kpow = np.clip(np.nan_to_num(cmd.kick_power), p.min_power, p.max_power)
    kdir = np.clip(np.nan_to_num(cmd.kick_dir), p.min_moment, p.max_moment)
    rx, ry = ball.x - body.x, ball.y - body.y
    dir_diff = np.abs(norm_deg(np.degrees(np.arctan2(ry, rx)) - body.body))
    dist_ball = np.hypot(rx, ry) - p.player_size - p.ball_size
    eff = kpow * p.kick_power_rate * (1.0 - 0.25 * dir_diff / 180.0 - 0.25 * dist_ball / p.kickable_margin)
    eff = np.where(kicking, eff, 0.0)
    kt = np.radians(body.body + kdir)
    bvx, bvy = _accelerated(ball.vx, ball.vy, eff * np.cos(kt), eff * np.sin(kt), p.ball_accel_max, p.ball_speed_max)
    moved = Ball(ball.x + bvx, ball.y + bvy, bvx * p.ball_decay, bvy * p.ball_decay)
    return after, moved


def sensed(body: Body) -> dict[str, np.ndarray]:
    """What each row's next sense_body says: speed (m a cycle, to 0.01) and its direction
    relative to the head (whole degrees), head angle (the neck's, whole degrees), stamina,
    effort and capacity."""
    head = body.head
    direction = np.where(
        body.speed > 0.0, np.rint(norm_deg(np.degrees(np.arctan2(body.vy, body.vx)) - head)), 0.0
    )
    return {
        "speed": np.round(body.speed, 2),
        "speed_dir": direction,
        "head_angle": np.rint(body.neck),
        "stamina": body.stamina,
        "effort": body.effort,
        "capacity": np.rint(body.capacity),
    }


def _accelerated(vx, vy, ax, ay, accel_max, speed_max):
    """The velocity after an acceleration (held to ``accel_max``), held to ``speed_max``;
    as rcssserver, a velocity is held only where there was an acceleration."""
    a = np.hypot(ax, ay)
    scale = np.where(a > accel_max, accel_max / np.maximum(a, 1e-12), 1.0)
    ax, ay = ax * scale, ay * scale
    nvx, nvy = vx + ax, vy + ay
    s = np.hypot(nvx, nvy)
    held = np.where(s > speed_max, speed_max / np.maximum(s, 1e-12), 1.0)
    pushed = (ax != 0.0) | (ay != 0.0)
    return np.where(pushed, nvx * held, vx), np.where(pushed, nvy * held, vy)


def _stamina(stamina, effort, recovery, capacity, p: BodyParams):
    """rcssserver's ``Player::updateStamina``, row by row."""
    low_rec = stamina <= p.recover_dec_thr * p.stamina_max
    recovery = np.where(low_rec & (recovery > p.recover_min), recovery - p.recover_dec, recovery)
    recovery = np.where(low_rec, np.maximum(recovery, p.recover_min), recovery)
    low_eff = stamina <= p.effort_dec_thr * p.stamina_max
    effort = np.where(low_eff & (effort > p.effort_min), effort - p.effort_dec, effort)
    effort = np.where(low_eff, np.maximum(effort, p.effort_min), effort)
    high = stamina >= p.effort_inc_thr * p.stamina_max
    effort = np.where(high & (effort < p.effort_max), np.minimum(effort + p.effort_inc, p.effort_max), effort)
    inc = np.minimum(recovery * p.stamina_inc_max, p.stamina_max - stamina)
    if p.stamina_capacity >= 0.0:
        inc = np.minimum(inc, capacity)
        capacity = np.maximum(0.0, capacity - inc)
    stamina = np.minimum(stamina + inc, p.stamina_max)
    return stamina, effort, recovery, capacity
