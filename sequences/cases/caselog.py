"""The case log: what an expert answered to each presented problem, one JSON line a record.

One format, one writer (:class:`CaseLogWriter`), one reader (:func:`read_caselog`); the
daemon writes it, and ``evaluate``, ``import``, ``run``, ``demo`` and the tests read it
through here (``docs/caselog.md``). The file starts with a header line, as sequence files
and case bases do::

    {"kind":"caselog","format":"rcss-fakeserver/caselog","format_version":1}
    {"kind":"case","sequence":"s1","feed":1,"step":0,"role":"target","cycle":3,"time":120,
     "client":{...},"commands":[...],"action":{...},"executed":true,"answer":{...},
     "wall":...,"problem":{...}}
    {"kind":"sequence_end","sequence":"s1","feed":1,"complete":true,"presented":20,...}

A case record is self-contained: the problem as presented (S), the action the expert took
(A), the problem's original time and the wire cycle (T), with every datagram of the cycle.
The writer only appends, flushes every record and can fsync, so a killed daemon leaves whole
lines, and a restart appends after them (the header is written once, to a new file). Logs
written before the header existed are read too.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import threading
from collections.abc import Iterator
from pathlib import Path

import attrs
import orjson

from .problem import Action, Problem
from .seqfile import (
    SequenceFileError,
    Where,
    action_from_json,
    action_line,
    iter_file_lines,
    problem_from_json,
    problem_to_json,
)
from .storage import AppendLog, Files, OutputError, describe_error

__all__ = [
    "CASELOG_FORMAT",
    "CASELOG_VERSION",
    "ClientRef",
    "LoggedDatagram",
    "CaseRecord",
    "CaseOutcome",
    "SequenceEndRecord",
    "CaseLogContents",
    "CaseLogWriter",
    "case_record_line",
    "case_line",
    "client_line",
    "datagram_line",
    "end_record_line",
    "iter_caselog",
    "parse_caselog_line",
    "read_caselog",
    "is_caselog",
]

CASELOG_FORMAT = "rcss-fakeserver/caselog"
CASELOG_VERSION = 1
_HEADER = json.dumps(
    {"kind": "caselog", "format": CASELOG_FORMAT, "format_version": CASELOG_VERSION},
    separators=(",", ":"),
)


@attrs.frozen
class ClientRef:
    """The client a record is of, as the server placed it: its team, number, side and
    protocol version; the daemon's number for the connection (``id``: one agent process
    from its init to its end; None in logs written before it was recorded); and its seat
    at its place (several experts may stand at one observed place, each in a game of its
    own: 1 for the first, 2 for one that came while the first was there, ...)."""

    team: str
    unum: int
    side: str | None = None
    version: int | None = None
    id: int | None = None
    seat: int = 1


@attrs.frozen
class LoggedDatagram:
    """One datagram the expert sent in the cycle: its text as received (``<zlib>`` for a
    compressed one), each command as the codec read it, and whether it had a syntax error."""

    raw: str
    parsed: tuple[str, ...] = ()
    error: bool = False


@attrs.frozen
class CaseRecord:
    sequence: str
    feed: int
    step: int
    role: str
    cycle: int  # the wire cycle it was presented in
    time: int  # the problem's original time
    client: ClientRef
    #: None only in a daemon's record of a compiled feed, written with the problem's line
    problem: Problem | None
    action: Action  # the first body command of the cycle (``none``: none)
    #: whether rcssserver's rules ran the action (a move in play_on does not run)
    executed: bool = False
    commands: tuple[LoggedDatagram, ...] = ()
    answer: Action | None = None  # the known answer, where the sequence had one
    wall: float = 0.0  # Unix time the cycle closed
    #: cycles the problem was shown for (a feed's ``hold``); the action is the first body
    #: command over all of them
    held: int = 1
    #: a closed-loop step (the problem as shown: from the observer the expert's commands
    #: moved) or the target after one: how far (m) that observer stood from the one the
    #: step was planned for, or at the target from the recorded one (None: not a loop)
    observer: float | None = None


@attrs.frozen
class SequenceEndRecord:
    sequence: str
    feed: int
    complete: bool
    presented: int
    problems: int
    client: ClientRef
    reason: str | None = None


@attrs.frozen
class CaseOutcome:
    """A case record's outcome only (what scoring needs): which problem, what was answered,
    what was known; read without decoding the problem and the datagrams."""

    sequence: str
    feed: int
    step: int
    role: str
    action: str  # the answered body action's name
    answer: str | None  # the known one's, where the sequence had it
    client: ClientRef


@attrs.frozen
class CaseLogContents:
    cases: tuple[CaseRecord, ...] = ()
    ends: tuple[SequenceEndRecord, ...] = ()
    #: lines that could not be read, each naming the file, line and field
    errors: tuple[SequenceFileError, ...] = ()


# ------------------------------------------------------------------------------ writing


def _client_json(c: ClientRef) -> dict:
    return {"team": c.team, "side": c.side, "unum": c.unum, "version": c.version, "id": c.id, "seat": c.seat}


#: the C string encoder ``json.dumps`` itself uses (ensure_ascii): a record line is spelt
#: out field by field, the same text ``json.dumps`` of its dict gives, in a third of the time
_str = json.encoder.encode_basestring_ascii


def _opt_str(x: str | None) -> str:
    return "null" if x is None else _str(x)


def client_line(c: ClientRef) -> str:
    """A record's ``client`` as its JSON text."""
    version = "null" if c.version is None else int(c.version)
    cid = "null" if c.id is None else int(c.id)
    return (
        f'{{"team":{_str(c.team)},"side":{_opt_str(c.side)},"unum":{int(c.unum)},"version":{version},'
        f'"id":{cid},"seat":{int(c.seat)}}}'
    )


def datagram_line(raw: str, parsed, error: bool) -> str:
    """One datagram of a record's ``commands`` as its JSON text."""
    texts = ",".join([_str(p) for p in parsed])
    return f'{{"raw":{_str(raw)},"parsed":[{texts}],"error":{"true" if error else "false"}}}'


def _datagram_line(d: LoggedDatagram) -> str:
    return datagram_line(d.raw, d.parsed, d.error)


def case_line(
    sequence: str, feed: int, step: int, role: str, cycle: int, time: int, client: str,
    commands: str, action: str, executed: bool, answer: str, wall: float, held: int, problem: str,
    observer: float | None = None,
) -> str:  # fmt: skip
    """A case record's line (no newline) from its fields, those of JSON form already as
    their text (``client``, ``commands``: the datagrams' JSON joined by commas, ``action``,
    ``answer``: ``null`` where none, ``problem``): the one layout of a case line, for
    :func:`case_record_line` and for a daemon that keeps a record's parts as text."""
    held_text = "" if held == 1 else f',"held":{int(held)}'
    if observer is not None:
        held_text += f',"observer":{float(round(observer, 4))!r}'
    return (
        f'{{"kind":"case","sequence":{_str(sequence)},"feed":{int(feed)},"step":{int(step)},'
        f'"role":{_str(role)},"cycle":{int(cycle)},"time":{int(time)},"client":{client},'
        f'"commands":[{commands}],"action":{action},"executed":{"true" if executed else "false"},'
        f'"answer":{answer},"wall":{float(round(wall, 6))!r}{held_text},"problem":{problem}}}'
    )


def case_record_line(r: CaseRecord, problem_json: str | None = None) -> str:
    """One case record as its log line (no newline). ``problem_json`` is the problem already
    serialised (``problem_to_json`` as compact JSON): a sequence's problems are serialised
    once, not once per presentation. The text is ``json.dumps`` of the record's fields in
    this order (a test holds it to that), written out directly: the log costs the daemon
    a few microseconds a record, not a dict and an encoder pass."""
    if problem_json is None:
        problem_json = json.dumps(problem_to_json(r.problem, r.step), separators=(",", ":"))
    return case_line(
        r.sequence, r.feed, r.step, r.role, r.cycle, r.time, client_line(r.client),
        ",".join([_datagram_line(d) for d in r.commands]), action_line(r.action), r.executed,
        "null" if r.answer is None else action_line(r.answer), r.wall, r.held, problem_json,
        r.observer,
    )  # fmt: skip


def end_record_line(r: SequenceEndRecord) -> str:
    return json.dumps(
        {
            "kind": "sequence_end",
            "sequence": r.sequence,
            "feed": r.feed,
            "complete": r.complete,
            "presented": r.presented,
            "problems": r.problems,
            "reason": r.reason,
            "client": _client_json(r.client),
        },
        separators=(",", ":"),
    )


class _BackgroundSync:
    """fsync of a file on a thread of its own, asked for without waiting: a daemon's event
    loop flushes each record at once (a killed daemon loses nothing written) and leaves the
    wait for the disk to this thread."""

    def __init__(self, fd: int) -> None:
        self.source = fd
        self._fd = os.dup(fd)
        self._want = threading.Event()
        self._stop = False
        self.done = 0  # fsyncs made
        self._thread = threading.Thread(target=self._run, name="caselog-fsync", daemon=True)
        self._thread.start()

    def request(self) -> None:
        self._want.set()

    def _run(self) -> None:
        while True:
            self._want.wait()
            self._want.clear()
            with contextlib.suppress(OSError):
                os.fsync(self._fd)
                self.done += 1
            if self._stop:
                return

    def close(self) -> None:
        self._stop = True
        self._want.set()
        self._thread.join(timeout=30)
        os.close(self._fd)


class CaseLogWriter:
    """Appends records to a case log (or only counts them, without a path).

    Records are taken in at once and written when the file takes them
    (:class:`~sequences.cases.storage.AppendLog`): a write that fails (no space, an I/O error, a
    read-only file system, the file removed) keeps every record not yet written in memory,
    leaves the file at its last whole record and says so in :attr:`fault`; :meth:`flush`
    tries again. Nothing taken in is lost while the process lives; :meth:`close` returns how
    many records could not be written at the end."""

    def __init__(self, path: Path | str | None, files: Files | None = None, recheck_s: float = 0.0) -> None:
        self.path = Path(path) if path is not None else None
        self._log: AppendLog | None = None
        self._syncer: _BackgroundSync | None = None
        self.cases = 0  # case records taken in
        self.ends = 0  # sequence-end records taken in
        if self.path is not None:
            try:
                if self.path.is_dir():
                    raise IsADirectoryError(errno.EISDIR, "is a directory")
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._log = AppendLog(self.path, files, (_HEADER + "\n").encode(), recheck_s)
            except OSError as exc:
                raise OutputError(self.path, exc) from None

    @property
    def records(self) -> int:
        """Records taken in (cases and sequence ends)."""
        return self.cases + self.ends

    @property
    def waiting(self) -> int:
        """Records taken in and not yet on file."""
        return self._log.waiting if self._log is not None else 0

    @property
    def fault(self) -> str | None:
        """Why the last write failed (``no space left on device``), or None."""
        if self._log is None or self._log.fault is None:
            return None
        return describe_error(self._log.fault)

    def write_case(
        self, record: CaseRecord, problem_json: str | None = None, flush: bool = True
    ) -> bool:
        """Take in a case record and write it at once, or (``flush=False``) with the next
        :meth:`flush`: a daemon writes a cycle's records and flushes them together, one
        write to the kernel a cycle instead of one a client. False while the file does not
        take the records in (they wait)."""
        self.cases += 1
        return self._write(case_record_line(record, problem_json), flush)

    def write_line(self, line: str, kind: str) -> None:
        """Take in a record's line already made (``kind``: ``case`` or ``sequence_end``),
        written with the next :meth:`flush`."""
        if kind == "case":
            self.cases += 1
        else:
            self.ends += 1
        if self._log is not None:
            self._log.append((line + "\n").encode())

    def write_end(self, record: SequenceEndRecord) -> bool:
        self.ends += 1
        return self._write(end_record_line(record))

    def _write(self, line: str, flush: bool = True) -> bool:
        if self._log is None:
            return True
        self._log.append((line + "\n").encode())
        return self._log.flush() if flush else self._log.fault is None

    def flush(self) -> bool:
        """Hand every record taken in to the kernel (a killed process loses none of it);
        False if some still wait (:attr:`fault` says why)."""
        return self._log.flush() if self._log is not None else True

    def sync(self, wait: bool = True) -> None:
        """Flush, and fsync: now, or (``wait=False``) on a thread of its own."""
        if self._log is None or not self._log.flush():
            return
        if wait:
            with contextlib.suppress(OSError):
                self._log.fsync()
            return
        if self._syncer is not None and self._syncer.source != self._log.fileno():
            self._syncer.close()  # the file was made again: sync the new one
            self._syncer = None
        if self._syncer is None:
            self._syncer = _BackgroundSync(self._log.fileno())
        self._syncer.request()

    def close(self) -> int:
        """Write what waits, fsync, close; returns the records that could not be written."""
        if self._log is None:
            return 0
        if self._syncer is not None:
            self._syncer.close()
            self._syncer = None
        lost = self._log.close()
        self._log = None
        return lost


# ------------------------------------------------------------------------------ reading


def _client_from_json(obj, where: Where, field: str) -> ClientRef:
    obj = where.mapping(obj, field)
    return ClientRef(
        team=where.string(obj, "team", field),
        unum=where.integer(obj, "unum", field),
        side=where.string(obj, "side", field, optional=True),
        version=where.integer(obj, "version", field, optional=True),
        id=where.integer(obj, "id", field, optional=True),
        seat=_seat(where, obj, field),
    )


def _seat(where: Where, obj: dict, field: str) -> int:
    seat = where.integer(obj, "seat", field, optional=True, default=1)
    if seat < 1:
        where.fail(f"{field}.seat", f"a seat is 1 or more, got {seat}")
    return seat


def _datagram_from_json(obj, where: Where, field: str) -> LoggedDatagram:
    obj = where.mapping(obj, field)
    parsed = obj.get("parsed", [])
    if not isinstance(parsed, list) or not all(isinstance(p, str) for p in parsed):
        where.fail(f"{field}.parsed", "expected a list of strings")
    error = obj.get("error", False)
    if not isinstance(error, bool):
        where.fail(f"{field}.error", f"expected true or false, got {json.dumps(error)}")
    return LoggedDatagram(where.string(obj, "raw", field), tuple(parsed), error)


def _bool(obj: dict, key: str, where: Where, field: str, default: bool) -> bool:
    v = obj.get(key, default)
    if not isinstance(v, bool):
        where.fail(f"{field}.{key}", f"expected true or false, got {json.dumps(v)}")
    return v


def _case_from_json(obj: dict, where: Where) -> CaseRecord:
    step = where.integer(obj, "step", "case")
    commands = obj.get("commands", [])
    if not isinstance(commands, list):
        where.fail("case.commands", "expected a list")
    if "problem" not in obj:
        where.fail("case.problem", "missing")
    if "action" not in obj:
        where.fail("case.action", "missing")
    problem = problem_from_json(obj["problem"], where, step)
    answer = obj.get("answer")
    return CaseRecord(
        sequence=where.string(obj, "sequence", "case"),
        feed=where.integer(obj, "feed", "case", optional=True, default=0),
        step=step,
        role=where.string(obj, "role", "case", optional=True, default=problem.role),
        cycle=where.integer(obj, "cycle", "case", optional=True, default=0),
        time=where.integer(obj, "time", "case", optional=True, default=problem.time),
        client=_client_from_json(obj.get("client"), where, "case.client"),
        problem=problem,
        action=action_from_json(obj["action"], where, "case.action"),
        executed=_bool(obj, "executed", where, "case", False),
        commands=tuple(
            _datagram_from_json(d, where, f"case.commands[{i}]") for i, d in enumerate(commands)
        ),
        answer=None if answer is None else action_from_json(answer, where, "case.answer"),
        wall=where.number(obj, "wall", "case", optional=True, default=0.0),
        held=where.integer(obj, "held", "case", optional=True, default=1),
        observer=where.number(obj, "observer", "case", optional=True),
    )


def _end_from_json(obj: dict, where: Where) -> SequenceEndRecord:
    return SequenceEndRecord(
        sequence=where.string(obj, "sequence", "sequence_end"),
        feed=where.integer(obj, "feed", "sequence_end", optional=True, default=0),
        complete=_bool(obj, "complete", where, "sequence_end", False),
        presented=where.integer(obj, "presented", "sequence_end", optional=True, default=0),
        problems=where.integer(obj, "problems", "sequence_end", optional=True, default=0),
        client=_client_from_json(obj.get("client"), where, "sequence_end.client"),
        reason=where.string(obj, "reason", "sequence_end", optional=True),
    )


def _outcome_from_json(obj: dict, where: Where) -> CaseOutcome:
    def name(field: str, optional: bool) -> str | None:
        value = obj.get(field)
        if value is None and optional:
            return None
        if not isinstance(value, dict) or not isinstance(value.get("name"), str):
            where.fail(f"case.{field}.name", "missing")
        return value["name"]

    return CaseOutcome(
        where.string(obj, "sequence", "case"),
        where.integer(obj, "feed", "case", optional=True, default=0),
        where.integer(obj, "step", "case"),
        where.string(obj, "role", "case"),
        name("action", False),
        name("answer", True),
        _client_from_json(obj.get("client"), where, "case.client"),
    )


def iter_caselog(
    path: Path | str, outcomes: bool = False
) -> Iterator[CaseRecord | CaseOutcome | SequenceEndRecord | SequenceFileError]:
    """Every record of a case log in order; a line that cannot be read yields its error
    (file, line, field) in its place and reading goes on. ``outcomes``: cases as
    :class:`CaseOutcome` (problems and datagrams not decoded: scoring 100,000 cases)."""
    name = str(path)
    lines = iter_file_lines(path)  # gzip or not
    while True:
        try:
            lineno, raw = next(lines)
        except StopIteration:
            return
        except SequenceFileError as exc:  # unreadable, cut short, binary: nothing after it
            yield exc
            return
        if not (line := raw.strip()):
            continue
        try:
            if (record := parse_caselog_line(line, name, lineno, outcomes)) is not None:
                yield record
        except SequenceFileError as exc:
            yield exc


def parse_caselog_line(line: str, name: str, lineno: int, outcomes: bool = False):
    """One line's record (None for the header); SequenceFileError names file, line, field."""
    where = Where(name, lineno)
    if outcomes and line.startswith('{"kind":"case",'):
        # this writer's case line ends in its problem, which an outcome does not need: read
        # the fields before it (a quote inside a JSON string is escaped, so the first
        # ',"problem":' is the record's own key); a line this does not read is read whole
        cut = line.find(',"problem":')
        if cut > 0:
            try:
                return _outcome_from_json(orjson.loads(line[:cut] + "}"), where)
            except (orjson.JSONDecodeError, SequenceFileError):
                pass
    try:
        obj = orjson.loads(line)
    except orjson.JSONDecodeError:
        try:  # json's message names the column (and reads what orjson does not)
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            where.fail("line", f"not JSON: {exc.msg} at column {exc.colno}")
    kind = obj.get("kind") if isinstance(obj, dict) else None
    if kind == "caselog":
        if obj.get("format") != CASELOG_FORMAT:
            where.fail("header.format", f"expected {CASELOG_FORMAT}")
        if obj.get("format_version") != CASELOG_VERSION:
            where.fail("header.format_version", f"this reader knows version {CASELOG_VERSION}")
        return None
    if kind == "case":
        return _outcome_from_json(obj, where) if outcomes else _case_from_json(obj, where)
    if kind == "sequence_end":
        return _end_from_json(obj, where)
    where.fail("kind", f'expected "case" or "sequence_end", got {json.dumps(kind)}')


def read_caselog(path: Path | str, outcomes: bool = False) -> CaseLogContents:
    """The whole case log, with the lines that could not be read apart (``outcomes``: the
    cases as :class:`CaseOutcome`)."""
    cases, ends, errors = [], [], []
    for item in iter_caselog(path, outcomes):
        if isinstance(item, (CaseRecord, CaseOutcome)):
            cases.append(item)
        elif isinstance(item, SequenceEndRecord):
            ends.append(item)
        else:
            errors.append(item)
    return CaseLogContents(tuple(cases), tuple(ends), tuple(errors))


def is_caselog(path: Path | str) -> bool:
    """Does the file's first line look like a case log (header, or a record of one)?"""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            first = fh.readline()
    except OSError:
        return False
    try:
        return json.loads(first).get("kind") in ("caselog", "case", "sequence_end")
    except (ValueError, AttributeError):
        return False
