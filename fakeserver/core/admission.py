"""Admitting a player: where an init is placed, the parameters it is sent, and what an
observed game's setup gave it. Plain functions of what they are given (the core holds the
state)."""

from __future__ import annotations

import collections

from ..protocol import PlayerParamMessage, PlayerType, PlayerTypeMessage, ServerParamMessage
from .results import GameSetup

__all__ = ["placement", "next_place", "game_setup", "init_messages"]


def placement(place, as_observed: bool, live, queue) -> tuple:
    """(side, unum, game) for an init, and the operator's places left (``place``, taken from
    the front as used; the list given is not changed).

    Without ``as_observed``: the first of ``place`` that no live client holds, else
    rcssserver's (None, None, None). With ``as_observed`` every client stands where an
    observed player stood, each in a game of its own, so several may stand at one place:
    the first of ``place`` as it is, else the observed place that has the most queued
    feeds for each client already standing there (the one fed first among equals); with
    the setup of that place's observed game (its first queued feed's). Nothing queued:
    rcssserver's order."""
    place = tuple(place)
    if not as_observed:
        taken = {(c.slot.side, c.slot.unum) for c in live}
        while place:
            (side, unum), place = place[0], place[1:]
            if (side, unum) not in taken:
                return (side, unum, None), place
        return (None, None, None), place
    demand = queue.demand()
    if place:
        (side, unum), place = place[0], place[1:]
        game = next((d.game for d in demand if d.place == (side, unum)), None)
        return (side, unum, game), place
    best = next_place(demand, collections.Counter((c.slot.side, c.slot.unum) for c in live))
    if best is None:
        return (None, None, None), place
    return (*best.place, best.game), place


def next_place(demand, standing):
    """Where the next expert should stand, of ``demand`` (what waits at each observed
    place: ``.place``, ``.feeds``, ``.first``, the number it was fed as), with ``standing``
    experts at each place already: a place nobody stands at first, then the most feeds for
    each expert standing there, the place fed first among equals; None where nothing waits.
    The daemon places an init by it, and an engine its experts."""
    waiting = [d for d in demand if d.feeds > 0]
    if not waiting:
        return None
    return max(waiting, key=lambda d: (standing[d.place] == 0, d.feeds / (standing[d.place] + 1), -d.first))


def game_setup(cid: int, game: dict, options) -> GameSetup:
    """What a client given an observed game's setup got from it, from the options and from
    rcssserver's defaults (a note for the log)."""
    observed, from_options, defaults = {}, [], 0
    given = set(options.given)
    for module, params in (("server", options.server), ("player", options.player)):
        have = game.get(f"{module}_params") or {}
        observed[module] = sum(1 for k in have if k in params.SPECS)
        for name in params.SPECS:
            if name in have:
                continue
            if f"{module}::{name}" in given:
                from_options.append(f"{module}::{name}={params[name]}")
            else:
                defaults += 1
    return GameSetup(cid, observed, tuple(game.get("supplied", ())), tuple(from_options), defaults)

def init_messages(conn, version: int, options, player_types, game: dict | None = None) -> list[bytes]:
    """server_param, player_param and the player types, for v7+: the fake server's own,
    or those of the observed game (``game``: a sequence header's ``extra["game"]``)."""
    if version < 7:
        return []
    server, player, types = options.server, options.player, player_types
    if game:
        if game.get("server_params"):
            known = {k: v for k, v in game["server_params"].items() if k in server.SPECS}
            # the clock is the daemon's, not the recorded game's: an expert told
            # synch_mode 0 on the synch clock never answers (think) with (done)
            known["synch_mode"] = server["synch_mode"]
            server = server.from_mapping(known, base=server)
        if game.get("player_params"):
            known = {k: v for k, v in game["player_params"].items() if k in player.SPECS}
            player = player.from_mapping(known, base=player)
        if game.get("player_types"):
            types = [PlayerType.from_mapping(t) for t in game["player_types"]]
    msgs = [
        conn.send(ServerParamMessage(server)),
        conn.send(PlayerParamMessage(player)),
    ]
    msgs += [conn.send(PlayerTypeMessage(t)) for t in types]
    return msgs
