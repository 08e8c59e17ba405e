"""Recording what one player and its server say to each other, sans-IO.

``fakeserver observe`` forwards every datagram between agents and a real rcssserver and hands
each one, with its arrival time and direction, to the player's :class:`PlayerRecorder`. The
recorder turns it into the lines of the two trace formats ``fakeserver import`` reads
(``shared/data/README.md``):

* ``.jsonl``: ``{"t": seconds, "dir": "s2c"|"c2s", "raw": text}`` per datagram, whole;
* ``.lsf``: one message per line, a datagram with several commands split into one line each.

zlib-compressed datagrams (after ``(compression N)``) are recorded inflated, and NULs are
stripped from the record (the wire keeps them). The player's name, ``TEAM_SIDE_UNUM``, comes
from its init (or reconnect) and the server's reply; until then lines are held back. The
recorder also counts what it saw for the summary. No sockets, no clock, no files.
"""

from __future__ import annotations

import contextlib
import json
from collections import Counter

import attrs

from ..protocol import (
    Init,
    InitReply,
    MessageParseError,
    Reconnect,
    ReconnectReply,
    RemoteProtocolError,
    decompress,
    parse_commands,
    parse_init_port,
    parse_server_message,
)
from ..protocol.events import BODY_COMMANDS
from .actions import action_of

__all__ = ["RecordedLines", "PlayerRecorder", "split_messages", "datagram_text"]


def datagram_text(data: bytes) -> tuple[str, bool]:
    """(text, compressed): the datagram's text as recorded, inflated if it came as zlib, with
    every NUL removed."""
    compressed = False
    if len(data) >= 2 and data[0] == 0x78:  # a zlib header; a message starts with "("
        try:
            data = decompress(data)
            compressed = True
        except MessageParseError:
            pass
    return data.replace(b"\0", b"").decode("latin-1"), compressed


def split_messages(text: str) -> list[str]:
    """The top-level ``(...)`` groups of a datagram's text, each a message (quotes in ``say``
    are respected); text outside any group is kept as its own line, so nothing is lost."""
    out: list[str] = []
    depth = 0
    start = 0
    quoted = False
    for i, ch in enumerate(text):
        if quoted:
            if ch == '"':
                quoted = False
            continue
        if ch == '"':
            quoted = True
        elif ch == "(":
            if depth == 0:
                stray = text[start:i].strip()
                if stray:
                    out.append(stray)
                start = i
            depth += 1
        elif ch == ")" and depth > 0:
            depth -= 1
            if depth == 0:
                out.append(text[start : i + 1])
                start = i + 1
    rest = text[start:].strip()
    if rest:
        out.append(rest)
    return out


@attrs.frozen
class RecordedLines:
    """What one datagram adds to the player's two files (each line without its newline)."""

    jsonl: tuple[str, ...]
    lsf: tuple[str, ...]


def _jsonl(t: float, direction: str, text: str) -> str:
    return json.dumps({"t": round(t, 6), "dir": direction, "raw": text})


class PlayerRecorder:
    """One player's recording: its name once known, its lines, its counts."""

    def __init__(self, fallback_name: str) -> None:
        self.fallback_name = fallback_name
        self.team: str | None = None
        self.side: str | None = None
        self.unum: int | None = None
        self.version = 3
        self._held_jsonl: list[str] = []
        self._held_lsf: list[str] = []
        self.datagrams = Counter()  # direction -> count
        self.bytes = Counter()
        self.messages = Counter()  # s2c heads: see, sense_body, hear, ...
        self.actions = Counter()  # c2s body commands per action
        self.compressed = 0
        self._times: set[int] = set()

    @property
    def name(self) -> str | None:
        """``TEAM_SIDE_UNUM`` once the server accepted the player, else None."""
        if self.team is None or self.side is None or self.unum is None:
            return None
        return f"{self.team}_{self.side}_{self.unum}"

    def datagram(self, t: float, direction: str, data: bytes) -> RecordedLines:
        """Record one datagram; returns the lines to write now (none while the name is not
        known yet: they are held and come out with the first line after it is)."""
        text, compressed = datagram_text(data)
        self.datagrams[direction] += 1
        self.bytes[direction] += len(data)
        self.compressed += compressed
        if direction == "c2s":
            self._client(text, data)
            lsf = split_messages(text)
        else:
            self._server(text)
            lsf = [text] if text else []
        jl = [_jsonl(t, direction, text)]
        if self.name is None:
            self._held_jsonl += jl
            self._held_lsf += lsf
            return RecordedLines((), ())
        if self._held_jsonl or self._held_lsf:
            jl = self._held_jsonl + jl
            lsf = self._held_lsf + lsf
            self._held_jsonl, self._held_lsf = [], []
        return RecordedLines(tuple(jl), tuple(lsf))

    def held(self) -> RecordedLines:
        """What is still held back (for a player the server never named), now released."""
        out = RecordedLines(tuple(self._held_jsonl), tuple(self._held_lsf))
        self._held_jsonl, self._held_lsf = [], []
        return out

    def _client(self, text: str, data: bytes) -> None:
        if self.name is None:
            try:
                first = parse_init_port(text.encode("latin-1"))
            except RemoteProtocolError:
                first = None
            if isinstance(first, Init):
                self.team = first.team
                self.version = int(first.version)
                return
            if isinstance(first, Reconnect):
                self.team, self.unum = first.team, first.unum
                return
        commands, _ = parse_commands(text)
        body = next((c for c in commands if type(c) in BODY_COMMANDS), None)
        if body is not None:
            self.actions[action_of(body).name] += 1

    def _server(self, text: str) -> None:
        head = text[1:].split(" ", 1)[0].split(")", 1)[0] if text.startswith("(") else ""
        self.messages[head or "?"] += 1
        if head == "sense_body":
            with contextlib.suppress(IndexError, ValueError):
                self._times.add(int(text.split(" ", 2)[1]))
        if self.name is not None or head not in ("init", "reconnect"):
            return
        try:
            event = parse_server_message(text, self.version)
        except MessageParseError:
            return
        if isinstance(event, InitReply):
            self.side, self.unum = event.side, int(event.unum)
        elif isinstance(event, ReconnectReply):
            self.side = event.side

    def summary(self) -> dict:
        """The counts ``fakeserver observe`` prints at the end, per player."""
        return {
            "player": self.name or self.fallback_name,
            "cycles": len(self._times),
            "sense_body": self.messages["sense_body"],
            "see": self.messages["see"],
            "hear": self.messages["hear"],
            "body_commands": dict(sorted(self.actions.items())),
            "datagrams": {"s2c": self.datagrams["s2c"], "c2s": self.datagrams["c2s"]},
            "bytes": {"s2c": self.bytes["s2c"], "c2s": self.bytes["c2s"]},
            "compressed": self.compressed,
        }
