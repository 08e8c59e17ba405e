"""The connector a method names, for a case base: the domain's Algorithm 1 (``stimulus``:
None, the default the domain uses itself), or a walk through the problems' worlds whose steps
are rendered by rcssserver's visual rules (``world``, ``runin``), which only this layer,
where the domain meets the codec, can render. The commands hand it to the domain's builders
(:func:`sequences.connecting.build.connect_problems` and the experiment designs)."""

from __future__ import annotations

import functools
import json

from sequences.connecting.runin import Physics
from sequences.connecting.world import Limits

from .runin import connect_runin
from .world import connect_world

__all__ = ["connector_for"]


def connector_for(method: str, cb=None, loop_target: float | None = None, loop_pull: float | None = None):
    """None for Algorithm 1 (``stimulus``); for ``world`` the bridge's world walk (``runin``:
    the walk to a run-in, :mod:`.runin`; ``closed``: the run-in's steps closed-loop, shown
    from the observer the expert's own commands move), rendered
    for the case base's protocol version (its first episode's, else 19), within the limits of
    its observed game's setup (:meth:`sequences.connecting.world.Limits.from_game`).
    ``loop_target`` (``closed`` only): the target after a closed loop is shown from the
    loop's observer where that stands within this many metres of the recorded one
    (sequences name it in their header: ``loop_target``); else as recorded. ``loop_pull``
    (``closed`` only): each closed step's observer is shown pulled that share of the way
    towards the plan's, rising over the loop (header ``loop_pull``)."""
    if (loop_target is not None or loop_pull is not None) and method != "closed":
        raise ValueError("loop_target and loop_pull are for the closed method")
    if loop_target is not None and not loop_target >= 0.0:
        raise ValueError(f"loop_target is a distance in metres, 0 or more, not {loop_target}")
    if loop_pull is not None and not 0.0 <= loop_pull <= 1.0:
        raise ValueError(f"loop_pull is a share, 0 to 1, not {loop_pull}")
    if method == "stimulus":
        return None
    episodes = getattr(cb, "episodes", ())
    version = next((e.version for e in episodes if e.version), 19)
    # the limits of the observed game's setup: its first episode's that has one
    first = next((e for e in episodes if e.game), None)
    game = json.loads(first.game) if first is not None else None
    unum = first.unum if first is not None else None
    # the same for every connection of a campaign's alpha: made once, not per gap
    limits = functools.cache(lambda alpha: Limits.from_game(game, unum, alpha))

    if method in ("runin", "closed"):
        physics = Physics.from_game(game, unum)
        looped = method == "closed"

        def connector(start, end, alpha, cycles=None):
            return connect_runin(
                start, end, alpha, version=version, limits=limits(alpha), physics=physics, cycles=cycles,
                closed=looped,
            )
    else:

        def connector(start, end, alpha, cycles=None):  # the world walk takes the steps it needs
            return connect_world(start, end, alpha, version=version, limits=limits(alpha))

    connector.method = method  # what the sequences' headers name
    connector.loop_target = loop_target
    connector.loop_pull = loop_pull
    return connector
