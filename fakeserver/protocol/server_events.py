"""Typed events of the rcssserver player protocol, server to client: the init replies, the
parameter messages, see, sense_body, hear, think, ok/error/warning, score, change_player_type,
and :class:`RawMessage` for what a player never gets (kept byte for byte). Frozen, slotted
attrs values, as the client-to-server events in :mod:`.events` are (which also re-exports
these: ``from .events import See`` still works)."""

from __future__ import annotations

import functools

import attrs

from .params import PlayerParams, PlayerType, ServerParams

# --------------------------------------------------------------------------------------------
# server -> client
# --------------------------------------------------------------------------------------------


@attrs.frozen
class InitReply:
    """``(init SIDE UNUM PLAYMODE)``."""

    side: str
    unum: int
    play_mode: str


@attrs.frozen
class ReconnectReply:
    """``(reconnect SIDE PLAYMODE)``."""

    side: str
    play_mode: str


@attrs.frozen
class ServerParamMessage:
    params: ServerParams


@attrs.frozen
class PlayerParamMessage:
    params: PlayerParams


@attrs.frozen
class PlayerTypeMessage:
    player_type: PlayerType


def _name_text(name: ObjectName, long_names: bool) -> str:
    kind = name.kind
    if name.close:
        return (_KIND_CLOSE_LONG if long_names else _KIND_CLOSE_SHORT)[kind]
    if kind == "player":
        if long_names:
            if name.team is None:
                return "player"
            if name.unum is None:
                return f"player {name.team}"
            return f"player {name.team} {name.unum}"
        if name.team is None:
            return "p"
        if name.unum is None:
            return f'p "{name.team}"'
        if name.goalie:
            return f'p "{name.team}" {name.unum} goalie'
        return f'p "{name.team}" {name.unum}'
    head = kind if long_names else _KIND_SHORT[kind]
    if name.marker:
        return head + " " + " ".join(name.marker)
    return head


_KIND_SHORT = {"flag": "f", "goal": "g", "ball": "b", "player": "p", "line": "l"}
_KIND_CLOSE_SHORT = {"flag": "F", "goal": "G", "ball": "B", "player": "P"}
_KIND_CLOSE_LONG = {"flag": "Flag", "goal": "Goal", "ball": "Ball", "player": "Player"}


@attrs.frozen
class ObjectName:
    """What a see says an object is.

    * ``kind``: ``flag``, ``goal``, ``ball``, ``player`` or ``line``.
    * ``marker``: the name tokens after the kind for flags, goals and lines (``("r", "t")`` for
      ``(f r t)``, ``("p", "l", "c")`` for ``(f p l c)``, ``("r",)`` for ``(g r)``).
    * ``team``, ``unum``, ``goalie``: what the name of a player says (any may be missing).
    * ``close``: seen only because it is within visible_distance outside the view cone: the
      bare capital ``(F)``, ``(G)``, ``(B)`` or ``(P)``.

    ``short`` and ``long`` are the name as written for v6+ (``p "TeamA" 2 goalie``) and for
    v5 and below (``player TeamA 2``; the long form has no goalie mark).
    """

    kind: str
    marker: tuple[str, ...] = ()
    team: str | None = None
    unum: int | None = None
    goalie: bool = False
    close: bool = False
    short: str = attrs.field(init=False, eq=False, repr=False)
    long: str = attrs.field(init=False, eq=False, repr=False)

    def __attrs_post_init__(self) -> None:
        if self.kind not in _KIND_SHORT:
            raise ValueError(f"unknown object kind {self.kind!r}")
        object.__setattr__(self, "short", _name_text(self, False))
        object.__setattr__(self, "long", _name_text(self, True))

    @property
    def identity(self) -> tuple:
        """What names this object across scenes: kind and marker, or team and unum."""
        if self.kind == "player":
            return ("player", self.team, self.unum)
        return (self.kind, *self.marker)


@attrs.frozen
class VisualObject:
    """One object of a see message: its :class:`ObjectName` and its values in wire order,
    None where the message leaves them out: ``dist`` (None in low quality), ``dir`` (int
    degrees, relative to the head), ``dist_chg``, ``dir_chg``, ``body``, ``head``,
    ``point_dir``, and ``action`` (``"t"`` tackling, ``"k"`` kicked, v13+)."""

    name: ObjectName
    dist: float | None = None
    dir: int = 0
    dist_chg: float | None = None
    dir_chg: float | None = None
    body: int | None = None
    head: int | None = None
    point_dir: int | None = None
    action: str | None = None

    kind = property(lambda self: self.name.kind)
    marker = property(lambda self: self.name.marker)
    team = property(lambda self: self.name.team)
    unum = property(lambda self: self.name.unum)
    goalie = property(lambda self: self.name.goalie)
    close = property(lambda self: self.name.close)
    identity = property(lambda self: self.name.identity)

    def as_row(self) -> tuple:
        return (
            self.name,
            self.dist,
            self.dir,
            self.dist_chg,
            self.dir_chg,
            self.body,
            self.head,
            self.point_dir,
            self.action,
        )


@attrs.frozen
class See:
    """``(see TIME OBJ ...)``.

    The objects are kept as ``rows``, one plain tuple per object in :class:`VisualObject` field
    order, because parsing a see must be cheap (trace import reads hundreds of thousands);
    ``objects`` gives them as :class:`VisualObject` values, built on first use. Build a see
    from objects with :meth:`from_objects`."""

    time: int
    rows: tuple[tuple, ...] = ()

    @classmethod
    def from_objects(cls, time: int, objects) -> See:
        return cls(time, tuple(o.as_row() for o in objects))

    @functools.cached_property
    def objects(self) -> tuple[VisualObject, ...]:
        return tuple(VisualObject(*row) for row in self.rows)


@attrs.frozen
class SenseBody:
    """``(sense_body TIME ...)`` in every layout of rcssserver 19 (bodysender.cpp).

    Fields a version does not send are None after parsing; when formatting, a None that the
    target version needs is written as rcssserver's initial value (0, ``none``, stamina 8000 ...).
    """

    time: int
    view_quality: str = "high"
    view_width: str = "normal"
    stamina: float = 8000.0
    effort: float = 1.0
    capacity: float | None = None  # v13+
    speed: float = 0.0
    speed_dir: int | None = None  # v6+
    head_angle: int | None = None  # v5+
    kick: int = 0
    dash: int = 0
    turn: int = 0
    say: int = 0
    turn_neck: int | None = None  # v5+
    catch: int | None = None  # v7+
    move: int | None = None
    change_view: int | None = None
    change_focus: int | None = None  # v18+
    arm_movable: int | None = None  # v8+
    arm_expires: int | None = None
    arm_target_dist: float | None = None
    arm_target_dir: int | None = None
    arm_count: int | None = None
    focus_target: tuple[str, int] | None = None  # v8+; None also when "none" is sent...
    focus_count: int | None = None  # ...so a v8+ sense_body is told by focus_count
    tackle_expires: int | None = None
    tackle_count: int | None = None
    collision: tuple[str, ...] | None = None  # v12+: () for none, or of ball/player/post
    foul_charged: int | None = None  # v14+
    foul_card: str | None = None  # none | yellow | red
    focus_point_dist: float | None = None  # v18+
    focus_point_dir: float | None = None


@attrs.frozen
class Hear:
    """``(hear TIME SENDER ...)``.

    ``sender``: ``referee``, ``self``, ``player`` (another player: ``direction`` and, v8+,
    ``team`` ``our``/``opp`` and for ``our`` the ``unum``), or a coach name (``coach`` for the
    trainer, ``online_coach_left`` / ``online_coach_right``). ``message`` is the text without
    quotes; None for the v8+ short forms ``(hear T our UNUM)`` and ``(hear T opp)`` sent when the
    hearing capacity is used up.
    """

    time: int
    sender: str
    message: str | None = None
    direction: float | None = None
    team: str | None = None
    unum: int | None = None


@attrs.frozen
class Think:
    """``(think)``, once per cycle in synch mode."""


@attrs.frozen
class Ok:
    """``(ok SUBJECT [DETAIL])``, e.g. ``(ok synch_see)``, ``(ok clang (ver 7 8))``."""

    subject: str
    detail: str | None = None


@attrs.frozen
class Error:
    """``(error REASON)``, with rcssserver's exact reason strings."""

    reason: str


@attrs.frozen
class Warning:  # noqa: A001 - the protocol's own word
    """``(warning REASON)``."""

    reason: str


@attrs.frozen
class Score:
    """``(score TIME OURS THEIRS)``."""

    time: int
    ours: int
    theirs: int


@attrs.frozen
class ChangePlayerType:
    """``(change_player_type UNUM TYPE)`` to teammates, ``(change_player_type UNUM)`` to opponents."""

    unum: int
    type_id: int | None = None


@attrs.frozen
class RawMessage:
    """A server message the player protocol does not define (trainer, coach and monitor
    messages such as ``see_global``, ``show``, ``(ok look ...)``), kept byte for byte."""

    text: str


ServerMessage = (
    InitReply
    | ReconnectReply
    | ServerParamMessage
    | PlayerParamMessage
    | PlayerTypeMessage
    | See
    | SenseBody
    | Hear
    | Think
    | Ok
    | Error
    | Warning
    | Score
    | ChangePlayerType
    | RawMessage
)
