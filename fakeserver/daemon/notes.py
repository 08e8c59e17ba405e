"""The core's notes (:mod:`fakeserver.core.results`) as structured log lines."""

from __future__ import annotations

from ..core.results import GameSetup, SequenceEnded, SequenceStarted, Silent

__all__ = ["log_notes"]


def log_notes(notes, runtimes: dict, log) -> bool:
    """The core's notes as log lines, each with its client's bound logger (``runtimes``);
    True when a feed started or ended (whoever waits on feeds is woken)."""
    for n in notes:
        rt = runtimes.get(n.client)
        bound = rt.log if rt is not None else log
        t = type(n)
        if t is SequenceStarted:
            bound.info(
                "sequence start",
                sequence=n.sequence,
                problems=n.problems,
                cycle=n.cycle,
            )
        elif t is SequenceEnded:
            (bound.info if n.complete else bound.warning)(
                "sequence end",
                sequence=n.sequence,
                complete=n.complete,
                presented=n.presented,
                cycle=n.cycle,
                **({"reason": n.reason} if n.reason else {}),
            )
        elif t is Silent:
            bound.warning("silent", cycles=n.cycles, cycle=n.cycle)
        elif t is GameSetup:
            bound.info(
                "game setup",
                observed=n.observed,
                supplied=list(n.supplied),
                assumed_from_options=list(n.assumed_from_options),
                assumed_defaults=n.assumed_defaults,
            )
    return any(type(n) in (SequenceStarted, SequenceEnded) for n in notes)
