"""The case log's lines of what the core recorded, sans-IO: a closed cycle's
:class:`~.results.PendingCase` and a sequence's end become their lines (the layout is
:mod:`sequences.cases.caselog`'s, the one reader and writer of the format), made from text the
feed already holds (the problem's checked line, its known answer's JSON) and a client's
JSON made once. (Commands are not cached by value: ``Dash(0.0) == Dash(-0.0)``, whose texts
differ.)"""

from __future__ import annotations

from sequences.cases.caselog import case_line, client_line, datagram_line
from sequences.cases.scene_json import action_line

from ..bridge.actions import action_of, command_text
from ..protocol import MAX_MESSAGE
from .feeding import Feed
from .results import PendingCase

__all__ = ["CaseLines"]

class CaseLines:
    """Makes a pending case's line (a value of its own, held by the core: nothing at module
    level)."""

    def __init__(self) -> None:
        self._clients: dict = {}
        #: a datagram's text in the log, by its bytes (as the parse, a value of the bytes)
        self._datagrams: dict = {}

    def case(self, p: PendingCase, feed: Feed) -> str:
        facts = feed.facts(p.step)
        client = self._clients.get(p.client)
        if client is None:
            client = self._clients[p.client] = client_line(p.client)
        commands = ",".join([self._datagram(*c) for c in p.commands])
        return case_line(
            feed.id, feed.number, p.step, facts.role, p.cycle, facts.time, client, commands,
            action_line(action_of(p.body)), p.body is not None and p.executed is p.body,
            feed.answer_json(p.step), p.wall, p.held,
            feed.problem_json(p.step) if p.shown is None else p.shown[1], p.observer,
        )  # fmt: skip


    def _datagram(self, data: bytes, compressed: bool, dg) -> str:
        key = (data, compressed)
        text = self._datagrams.get(key)
        if text is None:
            if len(self._datagrams) >= KEPT:
                self._datagrams.clear()
            text = self._datagrams[key] = _datagram(data, compressed, dg)
        return text


#: datagram texts remembered (let go all at once past this)
KEPT = 1024


def _datagram(data: bytes, compressed: bool, dg) -> str:
    """A datagram the expert sent, as the case log keeps it (:func:`~..bridge.actions.logged_datagram`)."""
    raw = "<zlib>" if compressed else data[:MAX_MESSAGE].split(b"\0", 1)[0].decode("latin-1")
    if dg is None:
        return datagram_line(raw, (), False)
    return datagram_line(raw, [command_text(c) for c in dg.commands], bool(dg.syntax_error))
