"""Admitting a player: where an init is placed, the parameters it is sent, and what an
observed game's setup gave it. Plain functions of what they are given (the core holds the
state)."""

from __future__ import annotations

from ..protocol import PlayerParamMessage, PlayerType, PlayerTypeMessage, ServerParamMessage
from .feeding import FeedState
from .results import GameSetup

__all__ = ["placement", "game_setup", "init_messages"]


def placement(place: list, as_observed: bool, live, queue) -> tuple:
    """(side, unum, game) for an init: ``place`` first (taken from the front as used), then
    with ``as_observed`` the observed player (and game setup) of the next queued sequence,
    else rcssserver's (None, None, None)."""
    taken = {(c.slot.side, c.slot.unum) for c in live}
    while place:
        side, unum = place.pop(0)
        if (side, unum) not in taken:
            return side, unum, None
    if not as_observed:
        return None, None, None
    for feed in queue.feeds:
        h = feed.sequence.header
        queued = feed.state is FeedState.QUEUED and feed.client is None
        if queued and h.unum is not None and (h.side, h.unum) not in taken:
            # the expert plays the observed player, in the observed game's setup
            return h.side, h.unum, dict(h.extra).get("game")
    return None, None, None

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
