"""Client-to-server messages: the init port and the player command grammar.

Init port (``Stadium::parsePlayerInit``, stadium.cpp): a message must begin with the bytes
``(init `` or ``(reconnect ``; the team name is what ``sscanf("%15[+-_a-zA-Z0-9]")`` reads
(the scanset ``+-_`` is the *range* 0x2B-0x5F); options ``(version V)`` (``%lf``) and ``(goalie)``
in any order. Every rejection raises :class:`RemoteProtocolError` with rcssserver's exact reply.

Dedicated port (``Player::parseMsg``): the bison grammar ``player_command_parser.ypp`` over the
flex lexer ``player_command_tok.lpp``, reproduced token for token: longest match, keywords
before names, ``INT``/``REAL``/``EXP`` numbers (``+10``, ``.5``, ``1e1``), quoted strings and the
unquoted ``(say ...)`` token with its character set. Commands reduced before a syntax error are
returned (rcssserver runs them) together with the error flag.

The same module formats commands for the client side (stub agents, proxies).
"""

from __future__ import annotations

import functools
import math
import re

from .errors import LocalProtocolError
from .events import (
    AttentionTo,
    Bye,
    Catch,
    ChangeFocus,
    ChangeView,
    Clang,
    Compression,
    Dash,
    Done,
    Ear,
    GaussianSee,
    Init,
    Kick,
    LongKick,
    Move,
    PlayerDatagram,
    PointTo,
    Reconnect,
    Say,
    ScoreRequest,
    SenseBodyRequest,
    SynchSee,
    Tackle,
    Turn,
    TurnNeck,
)
from .framing import MAX_MESSAGE
from .init_port import (
    ERR_FORM,
    ERR_NO_SUCH,
    ERR_TEAMNAME,
    ERR_TEAMNAME_LONG,
    ERR_UNKNOWN,
    format_init,
    parse_init_port,
)

__all__ = [
    "parse_init_port",
    "parse_player_datagram",
    "parse_commands",
    "format_command",
    "format_init",
    "SAY_CHARS",
]

# --------------------------------------------------------------------------------------------
# dedicated port: the lexer
# --------------------------------------------------------------------------------------------

#: the characters of a say message (the lexer's quoted-string and unquoted-say rules)
SAY_CHARS = "0-9A-Za-z().+*/?<>_ -"

_KEYWORDS = frozenset(
    "dash turn turn_neck change_focus kick long_kick catch say sense_body score move "
    "change_view compression bye done pointto attentionto tackle clang ear synch_see "
    "gaussian_see narrow normal wide low high on off our opp left right l r partial complete "
    "p c ver true false".split()
)
_KW_CANON = {"left": "l", "right": "r", "partial": "p", "complete": "c"}

# token kinds
LP, RP, KW, INT, REAL, STR, QSTR, UNQ_SAY, ERR = range(9)

_RE_NUMBER = re.compile(r"[+-]?(?:\d*\.\d+|\d+)(?:[eE][+-]?\d+)?")
_RE_INT_ONLY = re.compile(r"[+-]?\d+\Z")
_RE_STR = re.compile(r"[-_a-zA-Z0-9]+")
_RE_QSTR = re.compile(r'"[0-9A-Za-z().+\-*/?<>_ ]+"')
_RE_UNQ_SAY = re.compile(r"\(say [0-9A-Za-z().+\-*/?<>_ ]+\)")
_WS = " \t\n"


def _tokens(text: str):
    """Yield (kind, value) as the flex lexer would: longest match, first rule on a tie."""
    i = 0
    n = len(text)
    while i < n:
        ch = text[i]
        if ch in _WS:
            i += 1
            continue
        best_len = 0
        best = None
        if ch == "(":
            best_len, best = 1, (LP, None)
            m = _RE_UNQ_SAY.match(text, i)
            if m is not None:
                best_len, best = m.end() - i, (UNQ_SAY, m.group()[5:-1])
        elif ch == ")":
            best_len, best = 1, (RP, None)
        else:
            m = _RE_NUMBER.match(text, i)
            if m is not None:
                tok = m.group()
                if _RE_INT_ONLY.match(tok):
                    best_len, best = len(tok), (INT, tok)
                else:
                    best_len, best = len(tok), (REAL, tok)
            m = _RE_STR.match(text, i)
            if m is not None and m.end() - i > best_len:
                tok = m.group()
                best_len = len(tok)
                best = (KW, _KW_CANON.get(tok, tok)) if tok in _KEYWORDS else (STR, tok)
            if ch == '"':
                m = _RE_QSTR.match(text, i)
                if m is not None and m.end() - i > best_len:
                    best_len, best = m.end() - i, (QSTR, m.group()[1:-1])
        if best is None:
            yield (ERR, ch)
            return
        yield best
        i += best_len


# --------------------------------------------------------------------------------------------
# dedicated port: the grammar
# --------------------------------------------------------------------------------------------


class _Syntax(Exception):
    pass


class _Parser:
    __slots__ = ("toks", "pos")

    def __init__(self, toks: list) -> None:
        self.toks = toks
        self.pos = 0

    def peek(self, k: int = 0):
        p = self.pos + k
        return self.toks[p] if p < len(self.toks) else (None, None)

    def take(self):
        tok = self.peek()
        if tok[0] is None:
            raise _Syntax("end of input")
        self.pos += 1
        return tok

    def expect(self, kind, value=None):
        tok = self.take()
        if tok[0] != kind or (value is not None and tok[1] != value):
            raise _Syntax(f"expected {kind}/{value}, got {tok}")
        return tok[1]

    def number(self) -> float:
        kind, value = self.take()
        if kind in (INT, REAL):
            # as strtod reads it: a number beyond the double range is an infinity
            return float(value)
        raise _Syntax("expected a number")

    def integer(self) -> int:
        kind, value = self.take()
        if kind != INT:
            raise _Syntax("expected an integer")
        return int(value)

    def keyword(self, *allowed: str) -> str:
        kind, value = self.take()
        if kind != KW or value not in allowed:
            raise _Syntax(f"expected one of {allowed}")
        return value

    def is_number(self, k: int = 0) -> bool:
        return self.peek(k)[0] in (INT, REAL)

    def command(self):
        kind, value = self.take()
        if kind == UNQ_SAY:
            return Say(value, False)
        if kind != LP:
            raise _Syntax("expected (")
        kind, name = self.take()
        if kind != KW:
            raise _Syntax("expected a command name")
        handler = _COMMANDS.get(name)
        if handler is None:
            raise _Syntax(f"{name} is not a command")
        cmd = handler(self)
        self.expect(RP)
        return cmd


def _dash(p: _Parser) -> Dash:
    if p.is_number():
        power = p.number()
        if p.is_number():
            return Dash(power, p.number())
        return Dash(power)
    legs: dict[str, tuple[float, float]] = {}
    order = ""
    while p.peek()[0] == LP and len(order) < 2:
        p.take()
        side = p.keyword("l", "r")
        if side in legs:
            raise _Syntax("the same leg twice")
        legs[side] = (p.number(), p.number())
        order += side
        p.expect(RP)
    if not legs:
        raise _Syntax("dash needs a power or legs")
    return Dash(left=legs.get("l"), right=legs.get("r"), legs_order=order)


def _say(p: _Parser) -> Say:
    kind, value = p.take()
    if kind == QSTR:
        return Say(value, True)
    if kind == STR:  # (say hello) is lexed as UNQ_SAY; a STR here only follows odd spacing
        return Say(value, False)
    raise _Syntax("say needs a message")


def _change_view(p: _Parser) -> ChangeView:
    width = p.keyword("narrow", "normal", "wide")
    if p.peek()[0] == KW and p.peek()[1] in ("high", "low"):
        return ChangeView(width, p.take()[1])
    return ChangeView(width)


def _pointto(p: _Parser) -> PointTo:
    if p.peek() == (KW, "off"):
        p.take()
        return PointTo(False)
    return PointTo(True, p.number(), p.number())


def _attentionto(p: _Parser) -> AttentionTo:
    kind, value = p.take()
    if kind == KW and value == "off":
        return AttentionTo(False)
    if (kind == KW and value in ("our", "opp", "l", "r")) or kind == STR:
        return AttentionTo(True, value, p.integer())
    raise _Syntax("attentionto needs a team")


def _tackle(p: _Parser) -> Tackle:
    power = p.number()
    if p.peek()[0] == KW:
        value = p.keyword("on", "off", "true", "false")
        return Tackle(power, value in ("on", "true"))
    return Tackle(power)


def _clang(p: _Parser) -> Clang:
    p.expect(LP)
    p.expect(KW, "ver")
    lo = p.integer()
    hi = p.integer()
    p.expect(RP)
    return Clang(lo, hi)


def _ear(p: _Parser) -> Ear:
    p.expect(LP)
    on = p.keyword("on", "off") == "on"
    team = mode = None
    kind, value = p.peek()
    if (kind == KW and value in ("our", "opp", "l", "r")) or kind == STR:
        p.take()
        team = value
        kind, value = p.peek()
    if kind == KW and value in ("p", "c"):
        p.take()
        mode = value
    p.expect(RP)
    return Ear(on, team, mode)


_COMMANDS = {
    "dash": _dash,
    "turn": lambda p: Turn(p.number()),
    "turn_neck": lambda p: TurnNeck(p.number()),
    "change_focus": lambda p: ChangeFocus(p.number(), p.number()),
    "kick": lambda p: Kick(p.number(), p.number()),
    "long_kick": lambda p: LongKick(p.number(), p.number()),
    "catch": lambda p: Catch(p.number()),
    "say": _say,
    "sense_body": lambda p: SenseBodyRequest(),
    "score": lambda p: ScoreRequest(),
    "move": lambda p: Move(p.number(), p.number()),
    "change_view": _change_view,
    "compression": lambda p: Compression(p.integer()),
    "bye": lambda p: Bye(),
    "done": lambda p: Done(),
    "pointto": _pointto,
    "attentionto": _attentionto,
    "tackle": _tackle,
    "clang": _clang,
    "ear": _ear,
    "synch_see": lambda p: SynchSee(),
    "gaussian_see": lambda p: GaussianSee(),
}


def parse_commands(text: str) -> tuple[tuple, bool]:
    """(commands, syntax_error) for the text of one datagram: the commands reduced before any
    syntax error, and whether there was one. An empty text is a syntax error (the grammar
    needs at least one command)."""
    toks = list(_tokens(text))
    p = _Parser(toks)
    commands = []
    try:
        if not toks:
            raise _Syntax("no command")
        while p.pos < len(toks):
            commands.append(p.command())
    except _Syntax:
        return tuple(commands), True
    return tuple(commands), False


# A pure memo: agents send the same few datagrams ("(done)", "(turn_neck 0)") cycle after
# cycle, and the parse of a datagram never depends on anything else. It changes no result.
@functools.lru_cache(maxsize=4096)
def parse_player_datagram(data: bytes) -> PlayerDatagram:
    """One (already decompressed) datagram on a dedicated port, as ``Player::parseMsg`` reads
    it: cut to the 8192-byte receive buffer; a last byte that is not NUL is noted (v8+ get a
    warning) and the text is cut at the first NUL."""
    if not data:
        return PlayerDatagram(empty=True)
    data = data[:MAX_MESSAGE]
    not_null = data[-1] != 0
    nul = data.find(b"\0")
    if nul >= 0:
        data = data[:nul]
    commands, error = parse_commands(data.decode("latin-1"))
    return PlayerDatagram(commands, error, not_null)


# --------------------------------------------------------------------------------------------
# client side: commands to text
# --------------------------------------------------------------------------------------------


def _num(x: float) -> str:
    """A number as the lexer reads it back exactly: shortest repr, no trailing ``.0``."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise LocalProtocolError(f"not a number: {x!r}")
    if not math.isfinite(x):
        raise LocalProtocolError(f"the protocol has no {x!r}")
    if isinstance(x, int):
        return str(x)
    if x.is_integer() and abs(x) < 1e16:
        return str(int(x)) if x != 0 or math.copysign(1, x) > 0 else "-0"
    return repr(x)


@functools.lru_cache(maxsize=4096)
def format_command(cmd: object) -> str:
    """The text a client sends for ``cmd``."""
    t = type(cmd)
    if t is Dash:
        if cmd.power is not None:
            if cmd.direction is None:
                return f"(dash {_num(cmd.power)})"
            return f"(dash {_num(cmd.power)} {_num(cmd.direction)})"
        legs = {"l": cmd.left, "r": cmd.right}
        parts = [
            f"({side} {_num(legs[side][0])} {_num(legs[side][1])})"
            for side in cmd.legs_order
            if legs.get(side) is not None
        ]
        if not parts:
            raise LocalProtocolError("a dash needs a power or a leg")
        return "(dash " + " ".join(parts) + ")"
    if t is Turn:
        return f"(turn {_num(cmd.moment)})"
    if t is TurnNeck:
        return f"(turn_neck {_num(cmd.moment)})"
    if t is ChangeFocus:
        return f"(change_focus {_num(cmd.distance)} {_num(cmd.direction)})"
    if t is Kick:
        return f"(kick {_num(cmd.power)} {_num(cmd.direction)})"
    if t is LongKick:
        return f"(long_kick {_num(cmd.power)} {_num(cmd.direction)})"
    if t is Catch:
        return f"(catch {_num(cmd.direction)})"
    if t is Move:
        return f"(move {_num(cmd.x)} {_num(cmd.y)})"
    if t is Tackle:
        if cmd.foul is None:
            return f"(tackle {_num(cmd.power)})"
        return f"(tackle {_num(cmd.power)} {'on' if cmd.foul else 'off'})"
    if t is Say:
        if not re.fullmatch(r"[0-9A-Za-z().+\-*/?<>_ ]+", cmd.message):
            raise LocalProtocolError(
                f"say message has characters rcssserver rejects: {cmd.message!r}"
            )
        return f'(say "{cmd.message}")' if cmd.quoted else f"(say {cmd.message})"
    if t is SenseBodyRequest:
        return "(sense_body)"
    if t is ScoreRequest:
        return "(score)"
    if t is ChangeView:
        if cmd.quality is None:
            return f"(change_view {cmd.width})"
        return f"(change_view {cmd.width} {cmd.quality})"
    if t is Compression:
        return f"(compression {int(cmd.level)})"
    if t is Bye:
        return "(bye)"
    if t is Done:
        return "(done)"
    if t is PointTo:
        if not cmd.on:
            return "(pointto off)"
        return f"(pointto {_num(cmd.distance)} {_num(cmd.direction)})"
    if t is AttentionTo:
        if not cmd.on:
            return "(attentionto off)"
        return f"(attentionto {cmd.team} {int(cmd.unum)})"
    if t is Clang:
        return f"(clang (ver {int(cmd.min_version)} {int(cmd.max_version)}))"
    if t is Ear:
        inner = " ".join(x for x in ("on" if cmd.on else "off", cmd.team, cmd.mode) if x)
        return f"(ear ({inner}))"
    if t is SynchSee:
        return "(synch_see)"
    if t is GaussianSee:
        return "(gaussian_see)"
    if t is Init:
        return format_init(cmd)
    if t is Reconnect:
        return f"(reconnect {cmd.team} {cmd.unum})"
    raise LocalProtocolError(f"not a client command: {cmd!r}")


__all__ += ["ERR_UNKNOWN", "ERR_FORM", "ERR_TEAMNAME", "ERR_TEAMNAME_LONG", "ERR_NO_SUCH"]
