"""Typed events of the rcssserver player protocol.

Every event is a frozen, slotted attrs class, so events compare by value and tests read like the
protocol notes: ``assert parse(b"(turn 10)") == (Turn(10.0),)``.

Two families:

* client to server: :class:`Init`, :class:`Reconnect`, :class:`MonitorInit` (on the init port) and the
  player commands (:class:`Dash`, :class:`Turn`, ..., :class:`Done`) on the dedicated port;
* server to client: :class:`InitReply`, :class:`ReconnectReply`, :class:`ServerParamMessage`,
  :class:`PlayerParamMessage`, :class:`PlayerTypeMessage`, :class:`See`, :class:`SenseBody`,
  :class:`Hear`, :class:`Think`, :class:`Ok`, :class:`Error`, :class:`Warning`, :class:`Score`,
  :class:`ChangePlayerType`, and :class:`RawMessage` for trainer, coach and monitor messages that
  a player never gets (kept byte for byte).

Field values are the protocol's own: degrees, metres, the play mode names of rcssserver's
``PLAYMODE_STRINGS``, ``"l"``/``"r"`` for sides. A field that a protocol version does not carry is
``None`` after parsing.
"""

from __future__ import annotations

import functools

import attrs

from .params import PlayerParams, PlayerType, ServerParams

__all__ = [
    # client -> server
    "Init",
    "Reconnect",
    "MonitorInit",
    "Dash",
    "Turn",
    "TurnNeck",
    "ChangeFocus",
    "Kick",
    "LongKick",
    "Catch",
    "Move",
    "Tackle",
    "Say",
    "SenseBodyRequest",
    "ScoreRequest",
    "ChangeView",
    "Compression",
    "Bye",
    "Done",
    "PointTo",
    "AttentionTo",
    "Clang",
    "Ear",
    "SynchSee",
    "GaussianSee",
    "PlayerDatagram",
    "BODY_COMMANDS",
    "Command",
    # server -> client
    "InitReply",
    "ReconnectReply",
    "ServerParamMessage",
    "PlayerParamMessage",
    "PlayerTypeMessage",
    "ObjectName",
    "VisualObject",
    "See",
    "SenseBody",
    "Hear",
    "Think",
    "Ok",
    "Error",
    "Warning",
    "Score",
    "ChangePlayerType",
    "RawMessage",
    "ServerMessage",
]


# --------------------------------------------------------------------------------------------
# client -> server: the init port
# --------------------------------------------------------------------------------------------


@attrs.frozen
class Init:
    """``(init TEAM [(version V)] [(goalie)])``. ``version`` as sent (8.5 stays 8.5); the server
    picks its serializers by ``int(version)``."""

    team: str
    version: float = 3.0
    goalie: bool = False


@attrs.frozen
class Reconnect:
    """``(reconnect TEAM UNUM)``. ``unum`` is None when it could not be read: rcssserver then
    answers ``(error illegal_command_form)`` *and* ``(error no_such_team_or_player)``."""

    team: str
    unum: int | None


@attrs.frozen
class MonitorInit:
    """``(dispinit [version V])`` from a monitor. The fake server serves no monitors."""

    version: float = 1.0


# --------------------------------------------------------------------------------------------
# client -> server: player commands (the grammar of player_command_parser.ypp)
# --------------------------------------------------------------------------------------------


@attrs.frozen
class Dash:
    """``(dash P)``, ``(dash P D)``, or the leg form ``(dash (l P D) (r P D))`` (one leg or both,
    in either order; ``legs_order`` keeps the order as sent)."""

    power: float | None = None
    direction: float | None = None
    left: tuple[float, float] | None = None
    right: tuple[float, float] | None = None
    legs_order: str = "lr"


@attrs.frozen
class Turn:
    moment: float


@attrs.frozen
class TurnNeck:
    moment: float


@attrs.frozen
class ChangeFocus:
    distance: float
    direction: float


@attrs.frozen
class Kick:
    power: float
    direction: float


@attrs.frozen
class LongKick:
    power: float
    direction: float


@attrs.frozen
class Catch:
    direction: float


@attrs.frozen
class Move:
    x: float
    y: float


@attrs.frozen
class Tackle:
    """``(tackle P)`` or ``(tackle P on|off|true|false)``; ``foul`` is None in the short form."""

    power: float
    foul: bool | None = None


@attrs.frozen
class Say:
    """``(say MSG)`` unquoted, or ``(say "MSG")``; ``message`` is without the quotes."""

    message: str
    quoted: bool = False


@attrs.frozen
class SenseBodyRequest:
    """``(sense_body)``: the server answers with an extra sense_body at once."""


@attrs.frozen
class ScoreRequest:
    """``(score)``."""


@attrs.frozen
class ChangeView:
    """``(change_view WIDTH [QUALITY])``."""

    width: str  # narrow | normal | wide
    quality: str | None = None  # high | low


@attrs.frozen
class Compression:
    level: int


@attrs.frozen
class Bye:
    pass


@attrs.frozen
class Done:
    pass


@attrs.frozen
class PointTo:
    """``(pointto DIST DIR)``, or ``(pointto off)`` with ``on=False``."""

    on: bool
    distance: float = 0.0
    direction: float = 0.0


@attrs.frozen
class AttentionTo:
    """``(attentionto our|opp|l|r|left|right|TEAM UNUM)`` or ``(attentionto off)``.

    ``team`` is the token as sent (``our``, ``opp``, ``l``, ``left``, ... or a team name)."""

    on: bool
    team: str | None = None
    unum: int | None = None


@attrs.frozen
class Clang:
    """``(clang (ver MIN MAX))``."""

    min_version: int
    max_version: int


@attrs.frozen
class Ear:
    """``(ear (on|off [TEAM] [partial|complete]))``; tokens as sent."""

    on: bool
    team: str | None = None
    mode: str | None = None


@attrs.frozen
class SynchSee:
    pass


@attrs.frozen
class GaussianSee:
    pass


Command = (
    Dash
    | Turn
    | TurnNeck
    | ChangeFocus
    | Kick
    | LongKick
    | Catch
    | Move
    | Tackle
    | Say
    | SenseBodyRequest
    | ScoreRequest
    | ChangeView
    | Compression
    | Bye
    | Done
    | PointTo
    | AttentionTo
    | Clang
    | Ear
    | SynchSee
    | GaussianSee
)

#: The commands rcssserver runs at most once per cycle (``M_command_done``).
BODY_COMMANDS = (Dash, Turn, Kick, LongKick, Catch, Move, Tackle)


@attrs.frozen
class PlayerDatagram:
    """One datagram on a dedicated port, parsed as rcssserver parses it (``Player::parseMsg``).

    * ``commands``: every command the bison parser reduced, in order. On a syntax error the
      commands before it are still run by rcssserver (its actions fire on reduction), so they
      are here too, and ``syntax_error`` is True: answer ``(error illegal_command_form)`` after
      running them.
    * ``not_null_terminated``: the datagram's last byte was not NUL; a v8+ client gets
      ``(warning message_not_null_terminated)`` *before* anything runs (and the commands run).
    * ``empty``: a zero-length datagram, which rcssserver ignores.
    """

    commands: tuple = ()
    syntax_error: bool = False
    not_null_terminated: bool = False
    empty: bool = False

    def replies_before(self, version: int) -> tuple:
        """What rcssserver sends before running the commands."""
        if self.not_null_terminated and version >= 8:
            return (Warning("message_not_null_terminated"),)
        return ()

    def replies_after(self) -> tuple:
        """What rcssserver sends after running the commands."""
        if self.syntax_error:
            return (Error("illegal_command_form"),)
        return ()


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
