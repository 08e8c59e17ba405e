"""rcssserver's display protocol as text: the ``(show ...)`` a monitor gets and the game log
(``.rcg``, text versions 4 to 6) rcssserver writes, both ways, sans-IO.

Written as rcssserver 19 writes them (``src/serializermonitor.cpp``, ``dispsender.cpp``,
``initsenderlogger.cpp``, ``logger.cpp``): a game log is the header line (``ULG5``, ``ULG6``),
the server_param, player_param and player_type lines as a monitor gets them, then per
cycle a ``(playmode T MODE)`` line when the play mode changed, a ``(team T L R SL SR)`` line
when the teams or score did, and a ``(show T ...)``; ``(msg T BOARD "text")`` lines where a
message is recorded. A log's show is a monitor's show without ``(pm)`` and ``(tm)``; log
version V is written with the monitor serializer V-1 (v6: focus points and twelve counters;
v5: eleven counters and no focus point; v4: no stamina capacity either). Positions are
quantised to 0.0001 and directions to 0.001, printed as C++'s ostream prints a double.

:func:`read_rcg` reads such a file back into records, for the tests and for ``fakeserver
plot``; one :class:`RcgError` names the line that does not follow the grammar.
"""

from __future__ import annotations

import functools
import re

import attrs

__all__ = [
    "ShowBall",
    "ShowPlayer",
    "show_players",
    "player_text",
    "monitor_show",
    "log_header",
    "log_show",
    "log_playmode",
    "log_team",
    "log_msg",
    "MSG_BOARD",
    "RcgError",
    "RcgShow",
    "RcgRecord",
    "read_rcg",
]

MSG_BOARD = 1  # rcssserver's BoardType: MSG_BOARD 1, LOG_BOARD 2


@attrs.frozen(slots=True)
class ShowBall:
    x: float = 0.0
    y: float = 0.0
    vx: float = 0.0
    vy: float = 0.0


@attrs.frozen(slots=True)
class ShowPlayer:
    side: str
    unum: int
    type_id: int = 0
    state: int = 0x1  # 0x1 standing (enabled), 0x8 goalie; 0: disabled
    x: float = 0.0
    y: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    body: float = 0.0
    neck: float = 0.0
    quality: str = "h"  # "h" / "l"
    angle: float = 90.0  # the visible angle, degrees
    stamina: float = 8000.0
    effort: float = 1.0
    recovery: float = 1.0
    capacity: float = 130600.0
    #: kick dash turn catch move turn_neck change_view say tackle pointto attentionto
    #: change_focus
    counts: tuple[int, ...] = (0,) * 12


def _q(x: float, prec: float) -> str:
    """rcssserver's ``Quantize(x, prec)`` (rint(x / prec) * prec), printed as a C++ ostream
    prints a double (6 significant digits; the hot paths below write it out inline)."""
    return "%.6g" % (round(x / prec) * prec)


@functools.lru_cache(maxsize=64)
def _tail(version: int, quality: str, angle: float, stamina: float, effort: float,
          recovery: float, capacity: float, counts: tuple) -> str:  # fmt: skip
    """A player's view, focus point, stamina and counters (the same for most players)."""
    parts = ["(v %s %s)" % (quality, _q(angle, 1e-3))]
    if version >= 5:
        parts.append("(fp 0 0)")
    stamina = "(s %.6g %.6g %.6g" % (stamina, effort, recovery)
    parts.append(stamina + (" %.6g)" % capacity if version >= 4 else ")"))
    counts = counts if version >= 5 else counts[:11]
    parts.append("(c " + " ".join(map(str, counts)) + "))")
    return " ".join(parts)


def player_text(p: ShowPlayer, version: int) -> str:
    """One player of a show with the monitor serializer ``version`` (3-5); a writer keeps
    the text of players that do not change and gives it to :func:`show_players`."""
    head = "((%s %d) %d %s %.6g %.6g %.6g %.6g %.6g %.6g " % (
        p.side, p.unum, p.type_id, hex(p.state) if p.state else "0",
        round(p.x / 1e-4) * 1e-4, round(p.y / 1e-4) * 1e-4, round(p.vx / 1e-4) * 1e-4,
        round(p.vy / 1e-4) * 1e-4, round(p.body / 1e-3) * 1e-3, round(p.neck / 1e-3) * 1e-3,
    )  # fmt: skip
    return head + _tail(version, p.quality, p.angle, p.stamina, p.effort, p.recovery,
                        p.capacity, p.counts)  # fmt: skip


def show_players(version: int, ball: ShowBall, players) -> str:
    """The ball and the players of a show (with a space before each), serializer ``version``;
    a player may be given as its :func:`player_text`."""
    b = " ((b) %.6g %.6g %.6g %.6g)" % (
        round(ball.x / 1e-4) * 1e-4, round(ball.y / 1e-4) * 1e-4,
        round(ball.vx / 1e-4) * 1e-4, round(ball.vy / 1e-4) * 1e-4,
    )  # fmt: skip
    return b + "".join([" " + (p if type(p) is str else player_text(p, version)) for p in players])


def monitor_show(version: int, time: int, pm: int, team_l, team_r, ball, players) -> str:
    """A text monitor's ``(show ...)`` (monitor ``version`` 3-5)."""
    return (
        f"(show {time} (pm {pm}) (tm {team_l or 'null'} {team_r or 'null'} 0 0)"
        + show_players(version, ball, players)
        + ")"
    )


def log_header(version: int, server_param: str, player_param: str, player_types) -> str:
    """A game log's first lines: ``ULG<version>`` and the parameters (the texts a monitor
    gets at its init)."""
    if not 4 <= version <= 6:
        raise ValueError(f"text game logs are versions 4 to 6, not {version}")
    return "".join(f"{t}\n" for t in (f"ULG{version}", server_param, player_param, *player_types))


def log_show(version: int, time: int, ball: ShowBall, players) -> str:
    return f"(show {time}" + show_players(version - 1, ball, players) + ")\n"


def log_playmode(time: int, mode: str) -> str:
    return f"(playmode {time} {mode})\n"


def log_team(time: int, team_l, team_r, score_l: int = 0, score_r: int = 0) -> str:
    return f"(team {time} {team_l or 'null'} {team_r or 'null'} {score_l} {score_r})\n"


def log_msg(time: int, text: str, board: int = MSG_BOARD) -> str:
    """A message line (rcssserver puts newlines out as spaces; a double quote would end the
    string for a reader, so it goes out as a single one)."""
    return f'(msg {time} {board} "{text.replace(chr(10), " ").replace(chr(34), chr(39))}")\n'


# -- reading ---------------------------------------------------------------------------------


class RcgError(ValueError):
    """A game log line that does not follow the grammar; ``str`` names file and line."""

    def __init__(self, source: str, line: int, why: str) -> None:
        super().__init__(f"{source}:{line}: {why}")
        self.source, self.line, self.why = source, line, why


@attrs.frozen(slots=True)
class RcgShow:
    time: int
    ball: ShowBall
    players: tuple[ShowPlayer, ...]


@attrs.frozen(slots=True)
class RcgRecord:
    """One line: ``kind`` is header, server_param, player_param, player_type, playmode,
    team, show or msg; ``time`` where the line has one; ``fields``: the parsed rest
    (header: (version,); playmode: (mode,); team: (l, r, sl, sr, ...); msg: (board, text);
    the parameter lines: their text); ``show`` for a show."""

    kind: str
    line: int
    time: int | None = None
    fields: tuple = ()
    show: RcgShow | None = None


_NUM = r"-?(?:\d+\.?\d*(?:e[-+]?\d+)?|\.\d+(?:e[-+]?\d+)?|nan|inf)"
_BALL = re.compile(rf"\(\(b\) ({_NUM}) ({_NUM}) ({_NUM}) ({_NUM})\)")
_PLAYER = re.compile(
    rf"\(\(([lr]) (\d+)\) (\d+) (0|0x[0-9a-f]+) ({_NUM}) ({_NUM}) ({_NUM}) ({_NUM}) ({_NUM}) ({_NUM})"
    rf"(?: ({_NUM}) ({_NUM}))?"  # the arm's point, where it points
    rf" \(v ([hl]) ({_NUM})\)"
    rf"(?: \(fp ({_NUM}) ({_NUM})\))?"
    rf" \(s ({_NUM}) ({_NUM}) ({_NUM})(?: ({_NUM}))?\)"
    rf"(?: \(f ([lr]) (\d+)\))?"
    r" \(c ((?:\d+ )*\d+)\)\)"
)
_SHOW = re.compile(r"\(show (\d+)((?: \(pm \d+\))?(?: \(tm [^)]*\))?) (.*)\)$")


def _show(text: str, source: str, n: int) -> RcgShow:
    m = _SHOW.match(text)
    if m is None:
        raise RcgError(source, n, "a show must be (show TIME ((b) ...) ((SIDE UNUM) ...) ...)")
    rest = m.group(3)
    b = _BALL.match(rest)
    if b is None:
        raise RcgError(source, n, "a show's first object must be the ball ((b) X Y VX VY)")
    ball = ShowBall(*(float(v) for v in b.groups()))
    players, at = [], b.end()
    while at < len(rest):
        if rest[at] != " ":
            raise RcgError(source, n, f"after column {at} of the show: expected a space")
        p = _PLAYER.match(rest, at + 1)
        if p is None:
            raise RcgError(source, n, f"a player at column {at + 1} does not follow the grammar")
        g = p.groups()
        counts = tuple(int(c) for c in g[22].split())
        players.append(
            ShowPlayer(
                g[0], int(g[1]), int(g[2]), int(g[3], 16), *(float(v) for v in g[4:10]),
                g[12], float(g[13]), float(g[16]), float(g[17]), float(g[18]),
                float(g[19]) if g[19] is not None else 0.0, counts,
            )
        )  # fmt: skip
        at = p.end()
    return RcgShow(int(m.group(1)), ball, tuple(players))


def read_rcg(text: str, source: str = "<rcg>") -> list[RcgRecord]:
    """A text game log's records, in order; :class:`RcgError` for the first line that is
    not one."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    if not lines or not re.fullmatch(r"ULG[456]", lines[0]):
        raise RcgError(source, 1, "a text game log starts with ULG4, ULG5 or ULG6")
    out = [RcgRecord("header", 1, fields=(int(lines[0][3]),))]
    for n, line in enumerate(lines[1:], 2):
        head = re.match(r"\((\w+)", line)
        if head is None or not line.endswith(")"):
            raise RcgError(source, n, "a line must be one parenthesised record")
        kind = head.group(1)
        if kind in ("server_param", "player_param", "player_type"):
            out.append(RcgRecord(kind, n, fields=(line,)))
        elif kind == "show":
            s = _show(line, source, n)
            out.append(RcgRecord(kind, n, s.time, show=s))
        elif kind == "playmode" and (m := re.fullmatch(r"\(playmode (\d+) (\w+)\)", line)):
            out.append(RcgRecord(kind, n, int(m.group(1)), (m.group(2),)))
        elif kind == "team" and (m := re.fullmatch(r"\(team (\d+) (\S+) (\S+)((?: \d+)+)\)", line)):
            scores = tuple(int(v) for v in m.group(4).split())
            out.append(RcgRecord(kind, n, int(m.group(1)), (m.group(2), m.group(3), *scores)))
        elif kind == "msg" and (m := re.fullmatch(r'\(msg (\d+) (\d+) "(.*)"\)', line)):
            out.append(RcgRecord(kind, n, int(m.group(1)), (int(m.group(2)), m.group(3))))
        else:
            raise RcgError(source, n, f"not a game log record of a known form: ({kind} ...")
    return out
