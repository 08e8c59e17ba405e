"""Monitors, sans-IO: what the fake server tells a ``(dispinit version V)`` client.

rcssserver answers a monitor's init from a dedicated port with its server_param (every
parameter, those players never get included), player_param and the player types, then sends
``(show ...)`` every cycle: the time, the play mode, the teams and score, the ball and every
player the game has had (``shared/protocol``, s2a "monitor init on port 6000").

The fake server has no shared world: each client is shown the problems of its own sequence.
What it can show truthfully is what it holds: the time and play mode (of the first client,
as its clock is the one a single expert's run follows), the teams, the score (0 0: it keeps
none), and every player that connected, standing (0x1, a goalie 0x9) while connected and
disabled (0) once gone, at rcssserver's initial place off the field before kick-off, with its
own view mode and command counters; the ball at the centre. Text monitors v3 to v5 are
served (v5 byte for byte as rcssserver 19 sends it); binary (v1, v2) and JSON monitors get
``(error illegal_client_version)``.
"""

from __future__ import annotations

import attrs

from sequences.field import visible_angle

from ..protocol import PLAY_MODES, frame

__all__ = ["MonitorClient", "PlayerShow", "show_text", "monitor_show"]


@attrs.define
class MonitorClient:
    id: int
    addr: tuple[str, int]
    version: int


@attrs.frozen
class PlayerShow:
    side: str
    unum: int
    standing: bool
    goalie: bool = False
    type_id: int = 0
    #: "h"/"l" and the visible angle in degrees (``sequences.field.visible_angle``)
    quality: str = "h"
    angle: float = 90.0
    stamina: float = 8000.0
    effort: float = 1.0
    recovery: float = 1.0
    capacity: float = 130600.0
    #: kick dash turn catch move turn_neck change_view say tackle pointto attentionto
    #: change_focus
    counts: tuple[int, ...] = (0,) * 12


def _num(x: float) -> str:
    """As a C++ ostream prints a double by default (6 significant digits)."""
    return f"{x:.6g}"


def _player(p: PlayerShow, version: int) -> str:
    state = (0x1 if p.standing else 0) | (0x8 if p.goalie and p.standing else 0)
    x = -3 * p.unum if p.side == "l" else 3 * p.unum
    parts = [
        f"(({p.side} {p.unum}) {p.type_id} {hex(state) if state else 0} {x} -37 0 0 0 0",
        f"(v {p.quality} {_num(p.angle)})",
    ]
    if version >= 5:
        parts.append("(fp 0 0)")
    stamina = f"(s {_num(p.stamina)} {_num(p.effort)} {_num(p.recovery)}"
    parts.append(stamina + (f" {_num(p.capacity)})" if version >= 4 else ")"))
    counts = p.counts if version >= 5 else p.counts[:11]
    parts.append("(c " + " ".join(str(c) for c in counts) + "))")
    return " ".join(parts)


def show_text(
    version: int,
    time: int,
    play_mode: str,
    team_l: str | None,
    team_r: str | None,
    players: list[PlayerShow],
) -> str:
    """One ``(show ...)`` for a text monitor of ``version`` (3-5)."""
    pm = PLAY_MODES.index(play_mode) if play_mode in PLAY_MODES else 0
    head = f"(show {time} (pm {pm}) (tm {team_l or 'null'} {team_r or 'null'} 0 0) ((b) 0 0 0 0)"
    body = "".join(" " + _player(p, version) for p in players)
    return head + body + ")"


def monitor_show(mon: MonitorClient, roster, live_clients, options, presented_problem) -> bytes:
    """The ``(show ...)`` of this cycle for a monitor (``presented_problem(client_id)``: the
    problem a client is shown)."""
    first = live_clients[0] if live_clients else None
    live = {(c.slot.side, c.slot.unum): c for c in live_clients}
    players = []
    for team in sorted(roster.teams, key=lambda t: t.side):
        for unum in sorted(team.slots):
            slot = team.slots[unum]
            c = live.get((slot.side, unum))
            if c is None:
                players.append(PlayerShow(slot.side, unum, False))
                continue
            s = c.session
            k = s.counters
            body = None
            problem = presented_problem(c.id)
            if problem is not None:
                body = problem.scene.body
            players.append(
                PlayerShow(
                    slot.side, unum, True, slot.goalie, 0,
                    "h" if s.view_quality == "high" else "l",
                    visible_angle(s.view_width, s.synch_see, options.server["visible_angle"]),
                    *(
                        (body.stamina, body.effort, body.recovery, body.capacity)
                        if body is not None and body.stamina is not None
                        else (options.server["stamina_max"], 1.0, 1.0,
                              options.server["stamina_capacity"])
                    ),
                    (k.kick, k.dash, k.turn, k.catch, k.move, k.turn_neck, k.change_view,
                     k.say, k.tackle, k.arm, k.focus, k.change_focus),
                )
            )  # fmt: skip
    teams = {t.side: t.name for t in roster.teams}
    time = first.wire_time if first is not None else 0
    mode = first.play_mode if first is not None else "before_kick_off"
    return frame(show_text(mon.version, time, mode, teams.get("l"), teams.get("r"), players))
