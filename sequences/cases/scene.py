"""What one agent perceives in one cycle: seen objects and body sense.

These are domain values, not wire messages: the codec (``fakeserver.protocol``) turns them into
see and sense_body text for a given protocol version, and back.

Object kinds are the paper's types. A :class:`SeenObject` keeps its ``kind`` as the server
names it (``flag``, ``goal``, ``line``, ``ball``, ``player``) and, for players, the team it was
seen with; :func:`object_type` gives the paper's type relative to the observer's team
(``teammate``, ``opponent``, ``unknown player``).
"""

from __future__ import annotations

import math

import attrs

__all__ = [
    "SeenObject",
    "BodySense",
    "Heard",
    "Scene",
    "KINDS",
    "COUNTERS",
    "TYPES",
    "object_type",
]

KINDS = ("flag", "goal", "line", "ball", "player")
#: the command counters a sense_body reports, in its order
COUNTERS = (
    "kick",
    "dash",
    "turn",
    "say",
    "turn_neck",
    "catch",
    "move",
    "change_view",
    "change_focus",
)
#: the paper's object types
TYPES = ("ball", "goal", "flag", "line", "teammate", "opponent", "unknown player")


@attrs.frozen
class SeenObject:
    """One object as the agent saw it.

    Identity: ``kind``; ``marker`` (the flag, goal or line name tokens, e.g. ``("r", "t")`` for
    the flag ``f r t``, ``("l",)`` for goal l); ``team``, ``unum``, ``goalie`` where the agent
    could see them; ``close`` for objects seen only because they are within the visible
    distance outside the view cone (their identity is then unknown).

    Values (None where not seen): ``dist`` (m), ``dir`` (deg, relative to the head),
    ``dist_chg`` (m/cycle), ``dir_chg`` (deg/cycle), ``body`` and ``head`` (deg, the other
    player's facing relative to the observer's head), ``point_dir`` (deg), ``action``
    (``t`` tackling, ``k`` kicked).
    """

    kind: str
    marker: tuple[str, ...] = ()
    team: str | None = None
    unum: int | None = None
    goalie: bool = False
    close: bool = False
    dist: float | None = None
    dir: float = 0.0
    dist_chg: float | None = None
    dir_chg: float | None = None
    body: float | None = None
    head: float | None = None
    point_dir: float | None = None
    action: str | None = None

    @property
    def identity(self) -> tuple:
        """What names this object across scenes (None parts are unknown)."""
        if self.kind == "player":
            return ("player", self.team, self.unum)
        if self.close:
            return (self.kind, None)
        return (self.kind, *self.marker)

    @property
    def name(self) -> str:
        """A readable name: ``flag r t``, ``goal l``, ``ball``, ``player TeamA 2 goalie``, and
        ``flag ?`` for a close object, whose identity is unknown."""
        if self.close:
            return f"{self.kind} ?"
        if self.kind != "player":
            return " ".join((self.kind, *self.marker))
        parts = ["player"]
        if self.team is not None:
            parts.append(self.team)
            if self.unum is not None:
                parts.append(str(self.unum))
                if self.goalie:
                    parts.append("goalie")
        return " ".join(parts)


def object_type(obj: SeenObject, own_team: str | None) -> str:
    """The paper's type of ``obj`` for an observer of team ``own_team``."""
    if obj.kind != "player":
        return obj.kind
    if obj.team is None or own_team is None:
        return "unknown player"
    return "teammate" if obj.team == own_team else "opponent"


@attrs.frozen
class BodySense:
    """The agent's body sense (sense_body). Fields a trace's protocol version did not carry are
    None. ``counters`` holds the command counters by name (kick, dash, turn, say, turn_neck,
    catch, move, change_view, change_focus), as the observed server reported them."""

    view_quality: str = "high"
    view_width: str = "normal"
    stamina: float = 8000.0
    effort: float = 1.0
    capacity: float | None = None
    speed: float = 0.0
    speed_dir: float | None = None
    head_angle: float | None = None
    counters: tuple[tuple[str, int], ...] = ()
    arm: tuple[int, int, float, float, int] | None = None  # movable, expires, dist, dir, count
    focus_target: tuple[str, int] | None = None
    focus_count: int | None = None
    tackle: tuple[int, int] | None = None  # expires, count
    collision: tuple[str, ...] | None = None
    foul: tuple[int, str] | None = None  # charged, card
    focus_point: tuple[float, float] | None = None

    def counter(self, name: str, default: int = 0) -> int:
        return dict(self.counters).get(name, default)


@attrs.frozen
class Heard:
    """One hear message of the cycle: ``sender`` is ``referee``, ``self``, ``player`` or a coach
    name; ``direction``, ``team`` (``our``/``opp``) and ``unum`` for players.

    ``offset_ms`` is when it came, in ms from the cycle's sense_body: negative before it (the
    referee announces a new play mode in the step, just before the sense_body of the cycle it
    opens), None where the source did not say (it then follows the sense_body)."""

    sender: str
    message: str | None = None
    direction: float | None = None
    team: str | None = None
    unum: int | None = None
    offset_ms: float | None = None

    @property
    def before_sense_body(self) -> bool:
        """It came before its cycle's sense_body (a negative offset; -0.0 too: the referee's
        play_on can come 20 us before the sense_body, and rounds to -0.0)."""
        return self.offset_ms is not None and math.copysign(1.0, self.offset_ms) < 0


@attrs.frozen
class Scene:
    """What the agent perceived in one cycle: the see of the cycle (None when no see came in
    it), the body sense, and what it heard."""

    objects: tuple[SeenObject, ...] | None = None
    body: BodySense = attrs.Factory(BodySense)
    heard: tuple[Heard, ...] = ()
