"""Game logs of what the experts were shown, sans-IO: case records in, ``.rcg`` text out.

One :class:`GameLog` an expert (a client's team, number and seat at its place): its header (``ULG6`` and the
parameters the presenting server ran with), then for its case records, in order, what
rcssserver writes a cycle (:mod:`fakeserver.protocol.rcg`): a ``playmode`` line when the play
mode changed, a ``team`` line when the team names did (the expert's team on its side, the
other team's name as its sees give it), and a ``show`` at the record's wire cycle with the
presented problem placed on the field (:mod:`sequences.connecting.shown`); ``msg`` lines say which
sequence starts and, each cycle, the problem's step and role and what the expert answered
against the known answer, where rcssmonitor shows messages.

Every show has the 22 players (rcssmonitor reads no fewer): a slot nobody is placed in is a
disabled player at rcssserver's initial place off the field. The expert is shown as
rcssserver shows a player: standing (a goalie flagged), its body and
neck, its view, stamina, effort and command counters from the presented sense_body. The
others are placed where the problem's see puts them (their stamina as rcssserver's initial
one; their counters zero). Where a record has no see, or its observer cannot be localised,
the last placements are shown again, aged.
"""

from __future__ import annotations

import functools

from sequences.cases.caselog import CaseRecord
from sequences.cases.field import visible_angle
from sequences.connecting.shown import Frame, Placed, ShownWorld, worlds

from ..protocol import rcg

__all__ = ["GameLog", "COUNTERS", "expert_file", "frame_players", "absent_players",
           "show_ball"]

#: the monitor's command counters, in its order, by the sense_body's names
COUNTERS = ("kick", "dash", "turn", "catch", "move", "turn_neck", "change_view", "say",
            "tackle", "pointto", "attentionto", "change_focus")  # fmt: skip


class GameLog:
    """The ``.rcg`` text of one expert's presented cycles (version 5 or 6)."""

    def __init__(self, team: str, side: str, unum: int, params: tuple[str, str, tuple], *,
                 goalie: bool = False, version: int = 6, keep: int = 3) -> None:  # fmt: skip
        if version not in (5, 6):
            raise ValueError(f"game logs are written as text versions 5 or 6, not {version}")
        self.team, self.side, self.unum, self.goalie = team, side, unum, goalie
        self.version = version
        self.params = params  # server_param, player_param, player_types (monitor_params)
        self.keep = keep
        self._world: ShownWorld | None = None
        self._seen_team: str | None = None  # the observer's team name in the problems' sees
        self._mode: str | None = None
        self._teams: tuple | None = None
        self._feed: tuple | None = None
        self.shows = 0
        self._absent = absent_players(version - 1)  # the monitor serializer of the version

    def header(self) -> str:
        server, player, types = self.params
        return rcg.log_header(self.version, server, player, types)

    def records(self, records: list[CaseRecord], team_of=None) -> str:
        """The lines of these case records (the expert's, in order): their problems placed
        all at once. ``team_of``: sequence id -> the observer's team name in its problems'
        sees (the sequence header's ``team``); where it says none, the expert's own. A new
        team name starts a new world."""
        out = []
        for rec, placed in zip(records, worlds([r.problem for r in records]), strict=True):
            team = (team_of(rec.sequence) if team_of is not None else None) or self.team
            if self._world is None or team != self._seen_team:
                self._world = ShownWorld(self.side, self.unum, team, self.keep)
                self._seen_team = team
            out.append(self._cycle(rec, self._world.track(rec.problem.play_mode, *placed)))
        return "".join(out)

    def _cycle(self, rec: CaseRecord, frame: Frame) -> str:
        t = rec.cycle
        lines = []
        if frame.play_mode != self._mode:
            self._mode = frame.play_mode
            lines.append(rcg.log_playmode(t, frame.play_mode or "play_on"))
        teams = (self.team, frame.opponent) if self.side == "l" else (frame.opponent, self.team)
        if teams != self._teams:
            self._teams = teams
            lines.append(rcg.log_team(t, *teams))
        players = frame_players(frame, rec.problem.scene.body, self.goalie, self._absent)
        lines.append(rcg.log_show(self.version, t, show_ball(frame.ball), players))
        if (rec.sequence, rec.feed) != self._feed:
            self._feed = (rec.sequence, rec.feed)
            lines.append(rcg.log_msg(t, f"sequence {rec.sequence} (feed {rec.feed})"))
        known = f" (known {rec.answer.name})" if rec.answer is not None else ""
        lines.append(rcg.log_msg(t, f"{rec.sequence} step {rec.step} {rec.role}: "
                                    f"answered {rec.action.name}{known}"))  # fmt: skip
        self.shows += 1
        return "".join(lines)


def frame_players(frame: Frame, body, goalie: bool, absent: dict) -> list:
    """The 22 players of a show for a frame: those placed, the observer with what its
    sense_body says, and ``absent``'s text (:func:`absent_players`) for every other slot."""
    out = [_other(p) for p in frame.players]
    me = frame.observer
    if me is not None:
        counts = tuple(body.counter(c) for c in COUNTERS)
        out.append(
            rcg.ShowPlayer(
                me.side, me.unum, 0, 0x1 | (0x8 if goalie else 0), me.x, me.y, me.vx, me.vy,
                me.body, me.neck, "h" if body.view_quality == "high" else "l",
                visible_angle(body.view_width, True), body.stamina, body.effort, 1.0,
                body.capacity if body.capacity is not None else 130600.0, counts,
            )
        )  # fmt: skip
    # every slot, as rcssserver writes (and rcssmonitor reads) a show: a player not placed
    # is shown disabled at its initial place off the field (its text made once)
    placed = {(p.side, p.unum): p for p in out}
    return [placed.get(k) or absent[k] for k in _SLOTS]


@functools.lru_cache(maxsize=4)
def absent_players(serializer: int) -> dict:
    """The text of each slot's player, disabled at its initial place, for monitor
    serializer ``serializer`` (a log of version V is written with V - 1)."""
    return {
        (side, n): rcg.player_text(
            rcg.ShowPlayer(side, n, 0, 0, -3 * n if side == "l" else 3 * n, -37), serializer
        )
        for side, n in _SLOTS
    }


def expert_file(team: str, side: str | None, unum: int, seat: int = 1) -> str:
    """An expert's game log's file name: ``TEAM-SIDEUNUM.rcg``, ``TEAM-SIDEUNUM-SEAT.rcg``
    for the second expert and on at one place (the name's characters that are not letters,
    digits, ``_ . -`` as ``_``)."""
    safe = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "_.-") else "_" for ch in team)
    return f"{safe}-{side or 'l'}{unum}{'' if seat == 1 else f'-{seat}'}.rcg"


_SLOTS = tuple((side, n) for side in "lr" for n in range(1, 12))


def show_ball(b: Placed | None) -> rcg.ShowBall:
    """The ball of a show (at the centre, still, where it is not placed)."""
    return rcg.ShowBall() if b is None else rcg.ShowBall(b.x, b.y, b.vx, b.vy)


def _other(p: Placed) -> rcg.ShowPlayer:
    return rcg.ShowPlayer(p.side, p.unum, 0, 0x1 | (0x8 if p.goalie else 0), p.x, p.y, p.vx,
                          p.vy, p.body, p.neck)  # fmt: skip
