"""Reading traces of observed agents through the codec.

Two formats (``shared/data/README.md``):

* ``.lsf`` (plain or gzip): one message per line, the server's messages interleaved with the
  agent's own commands, in the order the agent saw or sent them;
* ``.jsonl`` (plain or gzip) from a recording proxy: ``{"t", "dir": "s2c"|"c2s", "raw"}`` per
  datagram.

Each line becomes a :class:`TraceLine` with its direction and events. A line that does not
parse is a :class:`TraceLine` with ``error`` set (file and line are kept), never dropped.
"""

from __future__ import annotations

import gzip
import json
from collections.abc import Iterator
from pathlib import Path

import attrs

from sequences.cases.seqfile import SequenceFileError

from ..protocol import (
    Init,
    MessageParseError,
    RawMessage,
    RemoteProtocolError,
    parse_commands,
    parse_init_port,
    parse_server_message,
)

__all__ = ["TraceLine", "read_trace", "open_text"]

# heads of messages only a server sends to a player
_SERVER_HEADS = frozenset(
    "see sense_body hear think server_param player_param player_type ok error warning score "
    "change_player_type reconnect fullstate".split()
)


@attrs.frozen
class TraceLine:
    path: str
    lineno: int
    direction: str  # "s2c" (from the server) or "c2s" (the agent's)
    text: str
    events: tuple = ()
    t: float | None = None
    error: str | None = None


def open_text(path: Path):
    path = Path(path)
    try:
        with path.open("rb") as fh:
            magic = fh.read(2)
    except IsADirectoryError:
        raise SequenceFileError(str(path), 0, "file", "is a directory, not a file") from None
    except OSError as exc:
        raise SequenceFileError(str(path), 0, "file", f"cannot read: {exc.strerror}") from None
    if magic == b"\x1f\x8b":
        return gzip.open(path, "rt", encoding="latin-1", newline="\n")
    return path.open("r", encoding="latin-1", newline="\n")


def _classify(text: str, version: int) -> tuple[str, tuple, str | None]:
    head = text[1:].split(" ", 1)[0].split(")", 1)[0] if text.startswith("(") else ""
    if head == "init":
        if text.startswith(("(init l ", "(init r ")):
            try:
                return "s2c", (parse_server_message(text, version),), None
            except MessageParseError as exc:
                return "s2c", (), str(exc)
        try:
            return "c2s", (parse_init_port(text.encode("latin-1")),), None
        except RemoteProtocolError as exc:
            return "c2s", (), f"rejected init: {exc.replies}"
    if head in _SERVER_HEADS:
        try:
            event = parse_server_message(text, version)
        except MessageParseError as exc:
            return "s2c", (), str(exc)
        if not isinstance(event, RawMessage):
            return "s2c", (event,), None
    commands, error = parse_commands(text)
    if error:
        return "c2s", commands, "not a server message and not a valid command"
    return "c2s", commands, None


#: what :func:`_lines` yields in place of the lines a gzip stream cut short did not hold
CUT_SHORT = "\0cut short"


def _lines(fh):
    """The file's lines; a gzip stream cut short (a recording proxy that was killed) ends
    after its last whole line with :data:`CUT_SHORT` (said as an error of the next line)."""
    try:
        yield from fh
    except EOFError:
        yield CUT_SHORT


def read_trace(path: Path, version: int | None = None) -> Iterator[TraceLine]:
    """Every line of a trace as a :class:`TraceLine`. The protocol version comes from the
    agent's own init line (``version`` overrides it)."""
    path = Path(path)
    name = str(path)
    is_jsonl = path.name.endswith((".jsonl", ".jsonl.gz"))
    current = version or 3
    with open_text(path) as fh:
        for lineno, raw in enumerate(_lines(fh), 1):
            if raw is CUT_SHORT:
                yield TraceLine(
                    name, lineno, "?", "",
                    error="the gzip stream is cut short here (a recording that was killed?)",
                )
                return
            raw = raw.rstrip("\r\n")  # Windows line ends (other labs' traces) too
            if not raw.strip():
                continue
            t = None
            forced_dir = None
            if is_jsonl:
                try:
                    rec = json.loads(raw)
                    text = rec["raw"].rstrip("\0")
                    t = float(rec["t"])
                    forced_dir = rec["dir"]
                except (ValueError, KeyError, TypeError) as exc:
                    yield TraceLine(name, lineno, "?", raw[:200], error=f"bad JSON line: {exc}")
                    continue
            else:
                text = raw.rstrip("\0")
            direction, events, error = _classify(text, current)
            if forced_dir is not None and forced_dir != direction and error is None:
                # the proxy knows the direction; parse again as that side
                if forced_dir == "s2c":
                    try:
                        events, direction = (parse_server_message(text, current),), "s2c"
                    except MessageParseError as exc:
                        error = str(exc)
                else:
                    direction = "c2s"
            for e in events:
                if isinstance(e, Init) and version is None:
                    current = int(e.version)
            yield TraceLine(name, lineno, direction, text, tuple(events), t, error)
