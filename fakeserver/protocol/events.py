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

import attrs

from .server_events import (  # the server-to-client events, part of this vocabulary
    ChangePlayerType,
    Error,
    Hear,
    InitReply,
    ObjectName,
    Ok,
    PlayerParamMessage,
    PlayerTypeMessage,
    RawMessage,
    ReconnectReply,
    Score,
    See,
    SenseBody,
    ServerMessage,
    ServerParamMessage,
    Think,
    VisualObject,
    Warning,
)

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


