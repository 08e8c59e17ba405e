"""Teams, sides and uniform numbers: rcssserver's init and reconnect rules, with no I/O.

``Stadium::initPlayer`` / ``Team::newPlayer`` / ``Stadium::reconnectPlayer`` (stadium.cpp,
team.cpp):

* the first team name seen gets the left side, the second the right, a third
  ``(error no_more_team)``; the name is taken *before* the version is checked;
* versions 1..19 (``int(version)``); 11 players a team, one goalie; otherwise
  ``(error no_more_player_or_goalie_or_illegal_client_version)``;
* unums in connection order; a player that said ``(bye)`` keeps its slot (the next init gets
  the next unum);
* ``(reconnect TEAM UNUM)`` works for any slot of a known team, used or not (a never-used slot
  speaks version 3), except in play_on.

Unlike rcssserver, an operator may ask for a given side and unum (``want``), so that an expert
plays the very player whose observations it is fed.
"""

from __future__ import annotations

import attrs

from ..protocol.client_messages import ERR_FORM, ERR_NO_SUCH
from ..protocol.errors import RemoteProtocolError
from ..protocol.events import Error, Init, Reconnect
from ..protocol.numbers import c_int

__all__ = ["Slot", "Roster", "MAX_PLAYERS", "ERR_NO_MORE_PLAYER", "ERR_NO_MORE_TEAM"]

MAX_PLAYERS = 11
ERR_NO_MORE_TEAM = Error("no_more_team")
ERR_NO_MORE_PLAYER = Error("no_more_player_or_goalie_or_illegal_client_version")
ERR_PLAYON = Error("cannot_reconnect_while_playon")


@attrs.frozen
class Slot:
    team: str
    side: str  # "l" | "r"
    unum: int
    version: int
    goalie: bool = False


@attrs.define
class _Team:
    name: str
    side: str
    slots: dict[int, Slot] = attrs.Factory(dict)
    next_unum: int = 1

    def goalie(self) -> Slot | None:
        return next((s for s in self.slots.values() if s.goalie), None)


@attrs.define
class Roster:
    """The two teams of one server. ``init`` and ``reconnect`` return the :class:`Slot` taken
    or raise :class:`RemoteProtocolError` carrying rcssserver's replies."""

    teams: list[_Team] = attrs.Factory(list)

    def team(self, name: str) -> _Team | None:
        return next((t for t in self.teams if t.name == name), None)

    def _team_for(self, name: str, want_side: str | None = None) -> _Team:
        team = self.team(name)
        if team is not None:
            return team
        if len(self.teams) >= 2:
            raise RemoteProtocolError("no more team", (ERR_NO_MORE_TEAM,))
        taken = {t.side for t in self.teams}
        side = (
            want_side
            if want_side and want_side not in taken
            else ("l" if "l" not in taken else "r")
        )
        team = _Team(name, side)
        self.teams.append(team)
        return team

    def init(
        self,
        init: Init,
        want_side: str | None = None,
        want_unum: int | None = None,
        takeover: bool = False,
    ) -> Slot:
        """``want_unum``: the operator's placement; ``takeover``: it may be a slot a player
        had and left (a restarted expert placed as the observed player again; rcssserver
        itself never gives an unum twice)."""
        team = self._team_for(init.team, want_side)
        version = c_int(init.version)  # rcssserver's (int): NaN, inf and 1e309 fail below
        if not 1 <= version <= 19:
            raise RemoteProtocolError("bad version", (ERR_NO_MORE_PLAYER,))
        goalie = team.goalie()
        if init.goalie and goalie is not None and not (takeover and goalie.unum == want_unum):
            raise RemoteProtocolError("second goalie", (ERR_NO_MORE_PLAYER,))
        if want_unum is not None:
            if not 1 <= want_unum <= MAX_PLAYERS or (want_unum in team.slots and not takeover):
                raise RemoteProtocolError("unum taken", (ERR_NO_MORE_PLAYER,))
            unum = want_unum
        else:
            unum = team.next_unum
            while unum in team.slots:
                unum += 1
            if unum > MAX_PLAYERS:
                raise RemoteProtocolError("team full", (ERR_NO_MORE_PLAYER,))
        slot = Slot(team.name, team.side, unum, version, init.goalie)
        team.slots[unum] = slot
        if want_unum is None:
            team.next_unum = unum + 1
        return slot

    def reconnect(self, rec: Reconnect, play_on: bool) -> Slot:
        if play_on:
            raise RemoteProtocolError("reconnect in play_on", (ERR_PLAYON,))
        if rec.unum is None:
            raise RemoteProtocolError("malformed reconnect", (ERR_FORM, ERR_NO_SUCH))
        team = self.team(rec.team)
        if team is None or not 1 <= rec.unum <= MAX_PLAYERS:
            raise RemoteProtocolError("no such team or player", (ERR_NO_SUCH,))
        slot = team.slots.get(rec.unum)
        if slot is None:
            # A never-used slot: rcssserver's pre-made players speak version 3. The team's
            # count does not change, so a later init still gets this unum (s2a).
            slot = Slot(team.name, team.side, rec.unum, 3, False)
        return slot
