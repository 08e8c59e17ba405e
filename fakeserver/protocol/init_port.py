"""The init port (``Stadium::parsePlayerInit``, stadium.cpp): a message must begin with the
bytes ``(init `` or ``(reconnect ``; the team name is what ``sscanf("%15[+-_a-zA-Z0-9]")``
reads (the scanset ``+-_`` is the *range* 0x2B-0x5F); options ``(version V)`` (``%lf``) and
``(goalie)`` in any order. Every rejection raises :class:`RemoteProtocolError` with
rcssserver's exact reply; the errors the roster gives are here too."""

from __future__ import annotations

import math
import re

from .errors import RemoteProtocolError
from .events import Error, Init, MonitorInit, Reconnect
from .framing import MAX_MESSAGE

# --------------------------------------------------------------------------------------------
# init port
# --------------------------------------------------------------------------------------------

_TEAM_CHARS = frozenset(
    [chr(c) for c in range(0x2B, 0x60)] + [chr(c) for c in range(ord("a"), ord("z") + 1)]
)
_C_SPACE = " \t\n\v\f\r"
# what strtod accepts (decimal, hex and inf/nan forms), after optional leading white space
_STRTOD = re.compile(
    r"[ \t\n\v\f\r]*([+-]?(?:(?:0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?\d+)?)"
    r"|(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|inf(?:inity)?|nan(?:\([0-9A-Za-z_]*\))?))",
    re.I,
)
_INT_SCAN = re.compile(r"[ \t\n\v\f\r]*([+-]?\d+)")

ERR_UNKNOWN = Error("unknown_command")
ERR_FORM = Error("illegal_command_form")
ERR_TEAMNAME = Error("illegal_teamname")
ERR_TEAMNAME_LONG = Error("illegal_teamname_or_too_long_teamname")
ERR_NO_SUCH = Error("no_such_team_or_player")


def _strtod(s: str, i: int) -> tuple[float, int] | None:
    m = _STRTOD.match(s, i)
    if m is None:
        return None
    tok = m.group(1)
    try:
        if tok.lstrip("+-")[:2].lower() == "0x":
            sign = -1.0 if tok.startswith("-") else 1.0
            body = tok.lstrip("+-")
            if "p" not in body.lower():
                body += "p0"
            try:
                value = sign * float.fromhex(body)
            except OverflowError:  # strtod gives HUGE_VAL
                value = sign * math.inf
        else:
            value = float(tok)
    except ValueError:
        return None
    return value, m.end()


def _skip_space(s: str, i: int) -> int:
    n = len(s)
    while i < n and s[i] in _C_SPACE:
        i += 1
    return i


def _init_port_text(data: bytes) -> str:
    """The C string rcssserver parses on port 6000: cut to the receive buffer, one trailing
    newline chopped, then cut at the first NUL."""
    data = data[:MAX_MESSAGE]
    if data.endswith(b"\n"):
        data = data[:-1]
    nul = data.find(b"\0")
    if nul >= 0:
        data = data[:nul]
    return data.decode("latin-1")


def parse_init_port(data: bytes) -> Init | Reconnect | MonitorInit | None:
    """A datagram to port 6000 from an unknown address, parsed as rcssserver parses it.

    Returns None for an empty datagram (rcssserver ignores it). Raises RemoteProtocolError with
    the exact replies for every rejection the message alone decides (team and slot checks are
    the server's, see :class:`fakeserver.core.roster.Roster`)."""
    if not data:
        return None
    msg = _init_port_text(data)
    if msg.startswith("(dispinit)"):
        return MonitorInit(1.0)
    mon = re.match(r"[ \t\n\v\f\r]*\([ \t\n\v\f\r]*dispinit[ \t\n\v\f\r]+version", msg)
    if mon:
        val = _strtod(msg, mon.end())
        if val is not None:
            return MonitorInit(val[0])
    if msg.startswith("(init "):
        return _parse_init(msg)
    if msg.startswith("(reconnect "):
        return _parse_reconnect(msg)
    raise RemoteProtocolError("unknown command", (ERR_UNKNOWN,))


def _parse_init(msg: str) -> Init:
    # sscanf(" ( init %15[+-_a-zA-Z0-9] %n "): the prefix "(init " is already known
    i = _skip_space(msg, len("(init "))
    start = i
    while i < len(msg) and i - start < 15 and msg[i] in _TEAM_CHARS:
        i += 1
    if i == start:
        raise RemoteProtocolError("no team name", (ERR_TEAMNAME,))
    team = msg[start:i]
    i = _skip_space(msg, i)
    n = len(msg)
    if i >= n or (msg[i] not in "()" and msg[i] not in _C_SPACE):
        raise RemoteProtocolError("bad or too long team name", (ERR_TEAMNAME_LONG,))
    while i < n and msg[i] != "(":
        i += 1
    version = 3.0
    goalie = False
    while i < n and msg[i] != ")":
        if msg.startswith("(version ", i):
            # sscanf(" ( version %lf ) %n ")
            j = i + len("(version ")
            val = _strtod(msg, j)
            if val is None:
                raise RemoteProtocolError("bad version", (ERR_FORM,))
            version, j = val
            j = _skip_space(msg, j)
            if j >= n or msg[j] != ")":
                raise RemoteProtocolError("bad version option", (ERR_FORM,))
            i = _skip_space(msg, j + 1)
        elif msg.startswith("(goalie)", i):
            goalie = True
            i += len("(goalie)")
        else:
            raise RemoteProtocolError("unknown init option", (ERR_FORM,))
        if i >= n or (msg[i] not in "()" and msg[i] not in _C_SPACE):
            raise RemoteProtocolError("bad init options", (ERR_FORM,))
        i = _skip_space(msg, i)
    return Init(team, version, goalie)


def _parse_reconnect(msg: str) -> Reconnect:
    # sscanf(" ( reconnect %127s %d ) "): fewer than 2 items -> illegal_command_form, and
    # rcssserver (missing return) then looks the team up anyway: no_such_team_or_player.
    i = _skip_space(msg, len("(reconnect "))
    j = i
    while j < len(msg) and msg[j] not in _C_SPACE and j - i < 127:
        j += 1
    team = msg[i:j]
    m = _INT_SCAN.match(msg, j)
    if not team or m is None:
        return Reconnect(team, None)
    return Reconnect(team, int(m.group(1)))


def format_init(init: Init) -> str:
    """The client side: ``(init TEAM (version V) [(goalie)])``."""
    v = init.version
    vtext = str(int(v)) if float(v).is_integer() else repr(float(v))
    out = f"(init {init.team} (version {vtext})"
    if init.goalie:
        out += " (goalie)"
    return out + ")"
