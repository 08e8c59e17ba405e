"""A run-in to the problem of interest: its own world integrated backwards by the game's
physics (issue 27, part 3; ``--method runin``, ``docs/connectors.md``).

The ablation (:mod:`sequences.experiments.ablation`) says what the last cycles give a world-model expert
such as helios-base: not one component but a recent history that agrees with itself and
with the problem it ends at (the ball's motion with its ``dist_chg``, the observer's motion
with its body sense, the clock). Algorithm 1 and the world walk arrive at the target from
another world, so its last steps disagree with what the target shows (a linear walk's ball
does not decay, its velocity is the walk's, not the target's). A run-in ends the other way
round: its last ``n`` steps are the target's world ``t - n .. t - 1`` as the game would have
had it, rewound from what the target shows:

* the ball rolls free: rcssserver's step is ``pos += vel; vel *= ball_decay``, so a cycle
  earlier it was at ``pos - vel / decay`` with ``vel / decay`` (held at ``ball_speed_max``:
  faster than that it was kicked, and a kick is not guessed);
* players, the observer among them, keep dashing as they are seen to: the velocity a see or
  sense_body reports is the one after the step's decay, so a player that holds its speed
  moved ``vel / player_decay`` a cycle (at most its ``player_speed_max``) and was seen with
  the same velocity a cycle earlier; their body and neck as in the target;
* the observer's body sense is the target's (its stamina, effort, speed and head angle;
  its command counters are the expert's own, the daemon counts them).

What is before the run-in comes from the world walk (:func:`sequences.connecting.world.walk`) from the
start to the run-in's first world; where the cycles that passed from the start to the target
are known (both of one episode), the walk and the run-in take that many between them. Where
the target has no see (no world of its own: the expert meets it with what it saw before),
the start's world runs on through those cycles by the same rules (:func:`advance`).
"""

from __future__ import annotations

import attrs
import numpy as np

from .world import Pose, Step, World, match_objects, player_types

__all__ = ["Physics", "rewind", "advance", "as_world", "with_unseen"]


@attrs.frozen
class Physics:
    """What the rewind needs of the game (rcssserver's defaults; ``from_game``: an observed
    game's server parameters)."""

    ball_decay: float = 0.94
    ball_speed_max: float = 3.0
    player_decay: float = 0.4
    player_speed_max: float = 1.05
    own_decay: float = 0.4  # the observer's player type's
    own_speed_max: float = 1.05

    @classmethod
    def from_game(cls, game: dict | None, unum: int | None = None) -> Physics:
        """The server's ball and player parameters, and the observer's player type's (its
        last ``change_player_type``) for its own motion."""
        game = game or {}
        sp = game.get("server_params") or {}
        base = cls()
        decay = float(sp.get("player_decay", base.player_decay))
        top = float(sp.get("player_speed_max", base.player_speed_max))
        types, own = player_types(game, unum)
        mine = types.get(own, {})
        return cls(
            float(sp.get("ball_decay", base.ball_decay)),
            float(sp.get("ball_speed_max", base.ball_speed_max)),
            decay,
            top,
            float(mine.get("player_decay", decay)),
            float(mine.get("player_speed_max", top)),
        )


def rewind(end: World, n: int, physics: Physics | None = None) -> list[Step]:
    """The ``n`` worlds before ``end`` as the game would have had them (module docstring),
    the earliest first; ``end`` itself is not among them."""
    if n < 0:
        raise ValueError(f"a run-in is 0 or more steps, not {n}")
    physics = physics or Physics()
    is_ball, xy, vel, moved, own = _motion(end, physics)
    x, y = end.pose.x, end.pose.y
    v = end.v
    out = []
    for _ in range(n):
        # a cycle back: the ball came from pos - vel / decay at vel / decay (at most its top
        # speed); players and the observer from pos - moved, seen with the same velocity
        earlier = _capped(vel[is_ball] / physics.ball_decay, physics.ball_speed_max)
        xy[is_ball] = xy[is_ball] - earlier
        vel[is_ball] = earlier
        xy[~is_ball] = xy[~is_ball] - moved[~is_ball]
        x, y = x - float(own[0]), y - float(own[1])
        pose = Pose(x, y, end.pose.head, end.pose.neck)
        out.append(Step(pose, v, end.objects, xy.copy(), vel.copy(), end.body.copy(), end.sense))
    return out[::-1]


def advance(start: World, n: int, physics: Physics | None = None) -> list[Step]:
    """The ``n`` worlds after ``start`` as the game would have them, by the rules :func:`rewind`
    undoes: the ball rolls on and decays, players and the observer keep dashing as they are
    seen to (their body and neck as in ``start``)."""
    if n < 0:
        raise ValueError(f"a run is 0 or more steps, not {n}")
    physics = physics or Physics()
    is_ball, xy, vel, moved, own = _motion(start, physics)
    x, y = start.pose.x, start.pose.y
    out = []
    for _ in range(n):
        xy[is_ball] = xy[is_ball] + vel[is_ball]
        vel[is_ball] = vel[is_ball] * physics.ball_decay
        xy[~is_ball] = xy[~is_ball] + moved[~is_ball]
        x, y = x + float(own[0]), y + float(own[1])
        pose = Pose(x, y, start.pose.head, start.pose.neck)
        out.append(Step(pose, start.v, start.objects, xy.copy(), vel.copy(), start.body.copy(), start.sense))
    return out


def _motion(world: World, physics: Physics):
    """What a run from ``world`` starts from: which objects are balls, copies of the positions
    and velocities, how far each player moves a cycle (``vel / player_decay``: the velocity
    seen is the one after the step's decay; at most the top speed) and the observer (by its
    own player type's), the same every cycle of the run."""
    is_ball = np.array([o.kind == "ball" for o in world.objects], dtype=bool)
    xy, vel = world.xy.astype(float).copy(), world.vel.astype(float).copy()
    moved = _capped(vel / physics.player_decay, physics.player_speed_max)
    own = _capped(np.array([world.v]) / physics.own_decay, physics.own_speed_max)[0]
    return is_ball, xy, vel, moved, own


def _capped(v: np.ndarray, top: float) -> np.ndarray:
    """Velocities (rows) no faster than ``top``."""
    v = np.asarray(v, dtype=float).reshape(-1, 2)
    speed = np.hypot(v[:, 0], v[:, 1])
    return v * np.where(speed > top, top / np.maximum(speed, 1e-12), 1.0)[:, None]


def as_world(step: Step) -> World:
    """A step as a world (to walk to it)."""
    return World(step.pose, step.v, step.objects, step.xy, step.vel, step.body, step.sense)


def with_unseen(run: list[Step], start: World, end: World, first: int, physics: Physics | None = None) -> list[Step]:
    """The run-in's steps with what the end does not see: the start's balls and players
    that match none of the end's (:func:`sequences.connecting.world.match_objects`), moved
    on from the start by the game's rules (:func:`advance`) to each step's cycle (``first``:
    the first step's, counted from the start). The run-in rewinds only what the target
    sees; an expert that turns its head on its way (a closed loop shows it where it looks)
    would have seen the rest."""
    pairs = match_objects(start, end)
    extra = [i for i, j in pairs if j is None]
    if not extra or not run:
        return run
    if first < 1:
        raise ValueError(f"the run-in's first step comes 1 or more cycles after the start, not {first}")
    moved = advance(start, first + len(run) - 1, physics)
    out = []
    for k, st in enumerate(run):
        w = moved[first + k - 1]  # the start's world that many cycles on
        out.append(
            Step(
                st.pose,
                st.v,
                (*st.objects, *(start.objects[i] for i in extra)),
                np.vstack([st.xy.reshape(-1, 2), w.xy[extra]]),
                np.vstack([st.vel.reshape(-1, 2), w.vel[extra]]),
                np.concatenate([st.body, start.body[extra]]),
                st.sense,
            )
        )
    return out
