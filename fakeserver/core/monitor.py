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

from sequences.cases.field import visible_angle
from sequences.connecting.shown import ShownWorld

from ..protocol import PLAY_MODES, frame, rcg
from ..protocol.rcg import ShowPlayer
from .gamelog import absent_players, frame_players, show_ball
from .player_types import default_player_types

__all__ = ["MonitorClient", "idle_player", "show_text", "monitor_show", "monitor_params", "FollowedWorld"]


@attrs.define
class MonitorClient:
    id: int
    addr: tuple[str, int]
    version: int


def monitor_params(options, player_types=None) -> tuple[str, str, tuple[str, ...]]:
    """What a monitor gets at its init, and a game log carries after its header line: every
    server parameter, the player parameters and the player types (by default those the
    options make)."""
    if player_types is None:
        player_types = default_player_types(options.player["player_types"])
    return (
        options.server.format_monitor(),
        options.player.format(19),
        tuple(t.format(19) for t in player_types),
    )


def idle_player(side: str, unum: int, standing: bool, goalie: bool = False, **rest) -> ShowPlayer:
    """A player as rcssserver shows it before kick-off: at its initial place off the field,
    standing (0x1, a goalie 0x9) while connected, disabled (0) once gone; ``rest``: its view,
    stamina and counters (:class:`~fakeserver.protocol.rcg.ShowPlayer`'s fields)."""
    state = (0x1 if standing else 0) | (0x8 if goalie and standing else 0)
    x = -3 * unum if side == "l" else 3 * unum
    return ShowPlayer(side, unum, 0, state, x, -37, **rest)


def show_text(
    version: int,
    time: int,
    play_mode: str,
    team_l: str | None,
    team_r: str | None,
    players: list[ShowPlayer],
) -> str:
    """One ``(show ...)`` for a text monitor of ``version`` (3-5), the ball at the centre."""
    pm = PLAY_MODES.index(play_mode) if play_mode in PLAY_MODES else 0
    return rcg.monitor_show(version, time, pm, team_l, team_r, rcg.ShowBall(), players)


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
                players.append(idle_player(slot.side, unum, False))
                continue
            s = c.session
            k = s.counters
            body = None
            problem = presented_problem(c.id)
            if problem is not None:
                body = problem.scene.body
            have = body is not None and body.stamina is not None
            players.append(
                idle_player(
                    slot.side, unum, True, slot.goalie,
                    quality="h" if s.view_quality == "high" else "l",
                    angle=visible_angle(s.view_width, s.synch_see, options.server["visible_angle"]),
                    stamina=body.stamina if have else options.server["stamina_max"],
                    effort=body.effort if have else 1.0,
                    recovery=1.0,  # (a sense_body does not say it)
                    capacity=body.capacity if have and body.capacity is not None
                    else options.server["stamina_capacity"],
                    counts=(k.kick, k.dash, k.turn, k.catch, k.move, k.turn_neck, k.change_view,
                            k.say, k.tackle, k.arm, k.focus, k.change_focus),
                )
            )  # fmt: skip
    teams = {t.side: t.name for t in roster.teams}
    time = first.wire_time if first is not None else 0
    mode = first.play_mode if first is not None else "before_kick_off"
    return frame(show_text(mon.version, time, mode, teams.get("l"), teams.get("r"), players))


@attrs.define
class FollowedWorld:
    """What monitors are shown while an expert is presented a problem: that expert's world
    (:mod:`sequences.connecting.shown`), the followed one (``target``: team and number; None: the first
    expert connected), placed each cycle it is presented a problem, with the play mode and
    the time it is shown; between sequences monitors get the plain show above."""

    target: tuple[str, int] | None = None
    _client: int | None = None
    _world: object = None
    _cycle: int = -1
    _frame: object = None

    def follow(self, target: tuple[str, int] | None) -> None:
        self.target, self._client, self._world = target, None, None

    def followed(self, live_clients):
        if self.target is None:
            return live_clients[0] if live_clients else None
        return next((c for c in live_clients
                     if (c.slot.team, c.slot.unum) == self.target), None)  # fmt: skip

    def show(self, version: int, cycle: int, live_clients, roster, presented_problem) -> bytes | None:
        """The followed expert's world as a ``(show ...)`` for a monitor of ``version``;
        None when it is not presented a problem this cycle. The frame is placed once a
        cycle, whatever the number of monitors."""
        c = self.followed(live_clients)
        problem = None if c is None else presented_problem(c.id)
        if problem is None:
            return None
        if cycle != self._cycle:
            feed = c.progress.presenting[0]
            team = feed.sequence.header.team or c.slot.team
            if self._client != c.id or self._world is None or self._world.team != team:
                self._client = c.id
                self._world = ShownWorld(c.slot.side, c.slot.unum, team)
            self._frame = self._world.step(problem)
            self._cycle = cycle
        placed = self._frame
        players = frame_players(placed, problem.scene.body, c.slot.goalie, absent_players(version))
        teams = {t.side: t.name for t in roster.teams}
        if placed.opponent is not None:
            teams.setdefault("r" if c.slot.side == "l" else "l", placed.opponent)
        mode = placed.play_mode or c.showing.play_mode
        pm = PLAY_MODES.index(mode) if mode in PLAY_MODES else 0
        ball = show_ball(placed.ball)
        return frame(
            rcg.monitor_show(version, c.showing.wire_time, pm, teams.get("l"), teams.get("r"), ball, players)
        )
