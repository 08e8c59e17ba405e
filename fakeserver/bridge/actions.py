"""The one rule between a body command on the wire and a case's :class:`Action`, both ways.

Trace import, the daemon's case log and the agents built on the codec (the stubs) all go
through these two functions, so that a command means the same action wherever it was seen.

=============================================  ==========================================
body command                                   action (name, args)
=============================================  ==========================================
``(dash P)`` / ``(dash P D)``                  ``dash (P,)`` / ``dash (P, D)``
``(dash (l P D) (r P D))`` (both legs)         ``dash (Pl, Dl, Pr, Dr)``
``(dash (l P D))`` or ``(dash (r P D))``       ``dash (P, D)`` (which leg is not kept)
``(turn M)``                                   ``turn (M,)``
``(kick P D)``, ``(long_kick P D)``            ``kick (P, D)`` (long_kick is a kick)
``(catch D)``                                  ``catch (D,)``
``(move X Y)``                                 ``move (X, Y)``
``(tackle P)`` / ``(tackle P on|off)``         ``tackle (P,)`` / ``tackle (P, 1 | 0)``
no body command in the cycle                   ``none ()``
=============================================  ==========================================

``action_of(command_of(a)) == a`` for every action; ``command_of(action_of(c))`` is ``c``
except where the table says what is not kept.
"""

from __future__ import annotations

from sequences.cases.caselog import LoggedDatagram
from sequences.cases.problem import Action

from ..protocol import (
    BODY_COMMANDS,
    MAX_MESSAGE,
    Catch,
    Dash,
    Kick,
    LocalProtocolError,
    LongKick,
    Move,
    PlayerDatagram,
    Tackle,
    Turn,
    format_command,
)

__all__ = ["action_of", "command_of", "first_body_command", "other_command", "logged_datagram"]


def action_of(cmd) -> Action:
    """The action a body command is (``none`` for None)."""
    if cmd is None:
        return Action()
    t = type(cmd)
    if t is Dash:
        if cmd.power is not None:
            args = (cmd.power,) if cmd.direction is None else (cmd.power, cmd.direction)
        elif cmd.left is not None and cmd.right is not None:
            args = (*cmd.left, *cmd.right)
        else:
            args = tuple(cmd.left or cmd.right)
        return Action("dash", tuple(float(a) for a in args))
    if t is Turn:
        return Action("turn", (float(cmd.moment),))
    if t is Kick or t is LongKick:
        return Action("kick", (float(cmd.power), float(cmd.direction)))
    if t is Catch:
        return Action("catch", (float(cmd.direction),))
    if t is Move:
        return Action("move", (float(cmd.x), float(cmd.y)))
    if t is Tackle:
        power = float(cmd.power)
        return Action("tackle", (power,) if cmd.foul is None else (power, float(cmd.foul)))
    raise ValueError(f"not a body command: {cmd!r}")


def command_of(action: Action):
    """The body command that carries ``action`` (None for ``none``)."""
    name, a = action.name, action.args
    if name == "none":
        return None
    if name == "dash":
        if len(a) == 4:
            return Dash(left=(a[0], a[1]), right=(a[2], a[3]))
        return Dash(a[0]) if len(a) == 1 else Dash(a[0], a[1])
    if name == "turn":
        return Turn(a[0])
    if name == "kick":
        return Kick(a[0], a[1])
    if name == "catch":
        return Catch(a[0])
    if name == "move":
        return Move(a[0], a[1])
    assert name == "tackle"
    return Tackle(a[0]) if len(a) == 1 else Tackle(a[0], bool(a[1]))


def first_body_command(dg: PlayerDatagram | None):
    """The first body command of a datagram (the one rcssserver runs), or None."""
    if dg is None:
        return None
    return next((c for c in dg.commands if type(c) in BODY_COMMANDS), None)


def other_command(cmd) -> tuple[str, tuple[str, ...]]:
    """A command that is not the cycle's action, as (name, args) text (``Action.others``)."""
    text = format_command(cmd)[1:-1]
    name, _, rest = text.partition(" ")
    return name, tuple(rest.split()) if rest else ()


def logged_datagram(data: bytes, compressed: bool, dg: PlayerDatagram | None) -> LoggedDatagram:
    """A datagram an expert sent, as the case log keeps it: its text up to the first NUL and
    at most rcssserver's 8192-byte buffer (the real server reads no more; ``<zlib>`` when it
    came compressed), each command as the codec read it."""
    raw = "<zlib>" if compressed else data[:MAX_MESSAGE].split(b"\0", 1)[0].decode("latin-1")
    parsed = () if dg is None else tuple(command_text(c) for c in dg.commands)
    return LoggedDatagram(raw, parsed, bool(dg and dg.syntax_error))


def command_text(cmd) -> str:
    """The codec's form of a command; for one the protocol cannot carry (``(dash 1e309)`` is
    read as strtod reads it, an infinity), its fields."""
    try:
        return format_command(cmd)
    except LocalProtocolError:
        return repr(cmd)
