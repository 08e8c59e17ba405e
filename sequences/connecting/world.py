"""The world behind a problem: where the observer stands and where everything it sees is, in
field coordinates; and a walk from one world to another by physically possible steps.

Algorithm 1 (:mod:`sequences.connecting.connectors`) moves each stimulus on its own, so the flags of a
connecting problem drift apart and an agent that localises itself from them is shown a field
that cannot exist (the paper's own caveat). Here a problem is first *localised*, as agents do
it, then the world is walked and each step seen again through the field model
(``fakeserver.bridge.world`` renders it by rcssserver's rules):

* :func:`localise`: the observer's position and head direction from the seen flags and goals:
  the weighted least-squares rigid fit of their seen positions (distance and direction,
  relative to the head) onto their field positions (a closed form, the 2-D Procrustes
  solution), each flag weighted by rcssserver's quantisation of its distance (about 0.5% of
  it in log steps of 0.01, plus the 0.1 m rounding) and of its direction (whole degrees);
  the body direction is the head's minus the neck angle of the body sense. Then the ball and
  players in field coordinates, and their velocities from ``dist_chg`` / ``dir_chg`` where
  seen (plus the observer's own, from the body sense).
* :func:`walk`: from the start world to the end world in K steps, every quantity moving
  linearly, K the least number of steps that keeps each one within its bound a step: alpha
  of its range (as Algorithm 1) and what the game allows (a player's top speed and turn, the
  ball's top speed, from rcssserver's defaults or the game's player type). Objects are matched
  by identity (the ball; players by team and unum), the rest by assignment on position
  (scipy's solver); an unmatched object stays where it was seen, and whether a step shows it
  is the view cone's business, not a rule on the stimulus.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from ..cases.field import LANDMARKS
from ..cases.scene import BodySense, Scene, SeenObject

__all__ = ["Pose", "World", "Limits", "localise", "world_of", "walk", "steps_needed", "landmark_xy", "match_objects", "norm_deg"]

_LANDMARK_XY = {(lm.kind, lm.marker): (lm.x, lm.y) for lm in LANDMARKS}


def landmark_xy(o: SeenObject) -> tuple[float, float] | None:
    """The field position of a seen flag or goal (None for anything else or unnamed)."""
    if o.kind not in ("flag", "goal") or o.close or not o.marker:
        return None
    return _LANDMARK_XY.get((o.kind, tuple(o.marker)))


@attrs.frozen
class Pose:
    x: float
    y: float
    head: float  # the head's direction on the field (deg, rcssserver's: y down, clockwise)
    neck: float = 0.0  # the head relative to the body (deg)
    #: root mean square distance (m) between the flags' field positions and where the pose
    #: puts their seen positions
    residual: float = 0.0
    flags: int = 0

    @property
    def body(self) -> float:
        return norm_deg(self.head - self.neck)


def norm_deg(a):
    """Degrees into [-180, 180) (floats and arrays)."""
    return (a + 180.0) % 360.0 - 180.0


def localise(scene: Scene) -> Pose | None:
    """The observer's pose from the scene's flags and goals (at least two with distances);
    None when there are fewer."""
    if not scene.objects:
        return None
    rows = [(landmark_xy(o), o.dist, o.dir) for o in scene.objects if o.dist is not None]
    rows = [(xy, d, a) for xy, d, a in rows if xy is not None]
    if len(rows) < 2:
        return None
    f = np.array([xy for xy, _d, _a in rows], dtype=float)
    d = np.array([r[1] for r in rows], dtype=float)
    a = np.radians([r[2] for r in rows])
    q = np.stack([d * np.cos(a), d * np.sin(a)], axis=1)  # seen positions, head frame
    # the error a flag's seen position carries: distance quantisation and direction rounding
    sigma = np.hypot(0.006 * d + 0.05, d * math.radians(0.5))
    w = 1.0 / sigma**2
    fc = (w[:, None] * f).sum(0) / w.sum()
    qc = (w[:, None] * q).sum(0) / w.sum()
    fr, qr = f - fc, q - qc
    cross = (w * (qr[:, 0] * fr[:, 1] - qr[:, 1] * fr[:, 0])).sum()
    dot = (w * (qr * fr).sum(1)).sum()
    h = math.atan2(cross, dot)
    rot = np.array([[math.cos(h), -math.sin(h)], [math.sin(h), math.cos(h)]])
    p = fc - rot @ qc
    resid = f - (p + q @ rot.T)
    neck = scene.body.head_angle or 0.0
    return Pose(
        float(p[0]),
        float(p[1]),
        float(norm_deg(math.degrees(h))),
        float(neck),
        float(np.sqrt((resid**2).sum(1).mean())),
        len(rows),
    )


@attrs.frozen(eq=False)
class World:
    """A problem's world: the observer's pose and velocity, and every seen ball and player
    in field coordinates. ``objects[m]`` is the seen object m stands for (its identity and
    the fields a step does not compute); ``xy[m]``, ``v[m]`` its position and velocity,
    ``body[m]`` its body direction on the field (NaN where not seen)."""

    pose: Pose
    v: tuple[float, float]
    objects: tuple[SeenObject, ...]
    xy: np.ndarray  # (M, 2)
    vel: np.ndarray  # (M, 2)
    body: np.ndarray  # (M,)
    sense: BodySense


def world_of(scene: Scene, pose: Pose | None = None) -> World | None:
    """The world of a scene (:func:`localise` unless ``pose`` is given); None when the
    observer cannot be localised."""
    pose = pose or localise(scene)
    if pose is None:
        return None
    sense = scene.body
    speed_dir = math.radians(pose.head + (sense.speed_dir or 0.0))
    v_self = (sense.speed * math.cos(speed_dir), sense.speed * math.sin(speed_dir))
    movers = [o for o in scene.objects or () if o.kind in ("ball", "player") and o.dist is not None]
    n = len(movers)
    xy, vel, body = np.zeros((n, 2)), np.zeros((n, 2)), np.full(n, np.nan)
    if n:
        d = np.array([o.dist for o in movers])
        ang = np.radians(pose.head + np.array([o.dir for o in movers]))
        e = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        t = np.stack([-np.sin(ang), np.cos(ang)], axis=1)
        xy = np.array([pose.x, pose.y]) + d[:, None] * e
        dchg = np.array([o.dist_chg if o.dist_chg is not None else 0.0 for o in movers])
        achg = np.array([o.dir_chg if o.dir_chg is not None else 0.0 for o in movers])
        vel = dchg[:, None] * e + (np.radians(achg) * d)[:, None] * t + np.array(v_self)
        body = np.array([pose.head + o.body if o.body is not None else np.nan for o in movers])
    return World(pose, v_self, tuple(movers), xy, vel, body, sense)


def player_types(game: dict, unum: int | None) -> tuple[dict, int]:
    """An observed game's player types by id, and the observer's (its last
    ``change_player_type``; 0, the default type, without one)."""
    types = {int(t.get("id", k)): t for k, t in enumerate(game.get("player_types") or [])}
    own = 0
    for u, t in game.get("change_player_types") or ():
        if u == unum and t is not None:
            own = int(t)
    return types, own


@attrs.frozen
class Limits:
    """How far a step may move each quantity: alpha of its range (``alpha``, as Algorithm 1)
    and what rcssserver allows in one cycle (defaults: player_speed_max 1.05 m, a turn of at
    most 180 deg, the neck 180 deg (its range), ball_speed_max 3.0 m)."""

    alpha: float = 0.05
    player_speed: float = 1.05  # the observer's (its player type's player_speed_max)
    turn: float = 180.0  # server::maxmoment
    neck: float = 180.0
    ball_speed: float = 3.0
    position_range: float = 125.1  # as Algorithm 1's distance range
    angle_range: float = 360.0
    other_speed: float = 1.05  # other players': the fastest player type's

    @classmethod
    def from_game(cls, game: dict | None, unum: int | None = None, alpha: float = 0.05) -> Limits:
        """The limits of an observed game's setup (a sequence header's ``game``): the
        observer's player type (its last ``change_player_type``), the fastest type for the
        others, the server's ``ball_speed_max`` and ``maxmoment``; rcssserver's defaults for
        what the setup does not say."""
        base = cls(alpha=alpha)
        if not game:
            return base
        sp = game.get("server_params") or {}
        types, own = player_types(game, unum)
        speeds = [float(t["player_speed_max"]) for t in types.values() if "player_speed_max" in t]
        return attrs.evolve(
            base,
            player_speed=float(types.get(own, {}).get("player_speed_max", sp.get("player_speed_max", base.player_speed))),
            other_speed=max(speeds) if speeds else float(sp.get("player_speed_max", base.other_speed)),
            ball_speed=float(sp.get("ball_speed_max", base.ball_speed)),
            turn=float(sp.get("maxmoment", base.turn)),
        )

    def position(self, kind: str) -> float:
        """A step's bound on a position: ``self`` (the observer), ``ball``, or another player."""
        top = {"ball": self.ball_speed, "self": self.player_speed}.get(kind, self.other_speed)
        return max(1e-6, min(self.alpha * self.position_range, top))

    def angle(self) -> float:
        return max(1e-6, min(self.alpha * self.angle_range, self.turn))


def match_objects(a: World, b: World) -> list[tuple[int | None, int | None]]:
    """Pairs (index in a, index in b) of the same objects: the ball with the ball, players of
    the same team and unum, the rest of each kind and team by least total distance; None on
    one side for the unmatched."""
    from scipy.optimize import linear_sum_assignment

    pairs: list[tuple[int | None, int | None]] = []
    used_a: set[int] = set()
    used_b: set[int] = set()
    for i, o in enumerate(a.objects):
        for j, p in enumerate(b.objects):
            if j in used_b or o.kind != p.kind:
                continue
            same = o.kind == "ball" or (o.unum is not None and (o.team, o.unum) == (p.team, p.unum))
            if same:
                pairs.append((i, j))
                used_a.add(i)
                used_b.add(j)
                break
    groups: dict = {}
    for i, o in enumerate(a.objects):
        if i not in used_a:
            groups.setdefault((o.kind, o.team), ([], []))[0].append(i)
    for j, p in enumerate(b.objects):
        if j not in used_b:
            groups.setdefault((p.kind, p.team), ([], []))[1].append(j)
    for ia, jb in groups.values():
        if ia and jb:
            cost = np.linalg.norm(a.xy[ia][:, None, :] - b.xy[jb][None, :, :], axis=2)
            r, c = linear_sum_assignment(cost)
            pairs += [(ia[x], jb[y]) for x, y in zip(r, c, strict=True)]
            ia = [i for k, i in enumerate(ia) if k not in set(r.tolist())]
            jb = [j for k, j in enumerate(jb) if k not in set(c.tolist())]
        pairs += [(i, None) for i in ia] + [(None, j) for j in jb]
    return pairs


def steps_needed(a: World, b: World, limits: Limits, pairs=None) -> int:
    """The least K such that no quantity moves more than its bound in a step."""
    pairs = match_objects(a, b) if pairs is None else pairs
    need = [
        math.hypot(b.pose.x - a.pose.x, b.pose.y - a.pose.y) / limits.position("self"),
        abs(norm_deg(b.pose.body - a.pose.body)) / limits.angle(),
        abs(b.pose.neck - a.pose.neck) / max(1e-6, min(limits.alpha * 180.0, limits.neck)),
    ]
    for i, j in pairs:
        if i is not None and j is not None:
            need.append(
                float(np.linalg.norm(b.xy[j] - a.xy[i])) / limits.position(a.objects[i].kind)
            )
    return max(1, math.ceil(max(need) - 1e-9))


@attrs.frozen(eq=False)
class Step:
    """One step of a walk: the observer's pose and velocity, and every object's position,
    velocity and body direction (``objects`` the seen objects they stand for)."""

    pose: Pose
    v: tuple[float, float]
    objects: tuple[SeenObject, ...]
    xy: np.ndarray
    vel: np.ndarray
    body: np.ndarray
    sense: BodySense


def _richer(x: SeenObject | None, y: SeenObject | None) -> SeenObject:
    """Of an object as seen at the start and at the end, the one that says more of who it
    is (a unum, else a team): the walk renders its identity wherever a step is near enough."""
    if x is None or y is None:
        return x if y is None else y

    def rank(o):
        return (o.unum is not None, o.team is not None)

    return y if rank(y) > rank(x) else x


def _speed_dir(sense: BodySense, v: tuple[float, float], head: float) -> float | None:
    """The direction of the observer's motion relative to its head, as the body sense says
    it (None where the protocol version has no such field)."""
    if sense.speed_dir is None:
        return None
    if math.hypot(*v) == 0.0:
        return 0.0
    return float(round(norm_deg(math.degrees(math.atan2(v[1], v[0])) - head)))


def walk(a: World, b: World, limits: Limits | None = None, k_steps: int | None = None) -> list[Step]:
    """The steps strictly between ``a`` and ``b`` (K - 1 of them; the K-th is ``b`` itself):
    every quantity at k/K of the way; an object seen in one world only stays where it was
    seen (moving with its velocity's decay is the game's, not known here). K is the least
    that keeps every step within ``limits``, or ``k_steps`` where given (the cycles that
    really passed between the two)."""
    limits = limits or Limits()
    pairs = match_objects(a, b)
    if k_steps is None:
        k_steps = steps_needed(a, b, limits, pairs)
    elif k_steps < 1:
        raise ValueError(f"a walk takes 1 or more steps, not {k_steps}")
    objects = tuple(
        _richer(a.objects[i] if i is not None else None, b.objects[j] if j is not None else None)
        for i, j in pairs
    )
    xa = np.array([a.xy[i] if i is not None else b.xy[j] for i, j in pairs]).reshape(-1, 2)
    xb = np.array([b.xy[j] if j is not None else a.xy[i] for i, j in pairs]).reshape(-1, 2)
    ba = np.array([a.body[i] if i is not None else b.body[j] for i, j in pairs])
    bb = np.array([b.body[j] if j is not None else a.body[i] for i, j in pairs])
    db = np.where(np.isnan(ba) | np.isnan(bb), 0.0, norm_deg(bb - ba))
    out = []
    prev_xy, prev_pose = xa, (a.pose.x, a.pose.y)
    for k in range(1, k_steps):
        t = k / k_steps
        x = a.pose.x + t * (b.pose.x - a.pose.x)
        y = a.pose.y + t * (b.pose.y - a.pose.y)
        body = float(norm_deg(a.pose.body + t * norm_deg(b.pose.body - a.pose.body)))
        neck = a.pose.neck + t * (b.pose.neck - a.pose.neck)
        xy = xa + t * (xb - xa)
        vel = xy - prev_xy  # what moved them this step
        v = (x - prev_pose[0], y - prev_pose[1])
        sense = attrs.evolve(
            a.sense,
            stamina=a.sense.stamina + t * (b.sense.stamina - a.sense.stamina),
            effort=a.sense.effort + t * (b.sense.effort - a.sense.effort),
            speed=round(math.hypot(*v), 2),
            speed_dir=_speed_dir(a.sense, v, body + neck),
            head_angle=None if a.sense.head_angle is None else float(round(neck)),
        )
        out.append(
            Step(
                Pose(x, y, float(norm_deg(body + neck)), float(neck)),
                v,
                objects,
                xy,
                vel,
                np.where(np.isnan(ba), bb, ba + t * db),
                sense,
            )
        )
        prev_xy, prev_pose = xy, (x, y)
    return out
