"""The sequence file: JSON lines, a versioned header, then one problem per line.

Documented in ``docs/sequences.md``. Every error names the file, the line and the field::

    seq.jsonl:3: problems[2].see[4].dist: expected a number or null, got "far"

Reading validates everything; writing produces exactly what reading accepts.
"""

from __future__ import annotations

import collections.abc
import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import attrs
import orjson

from .problem import ROLES, Problem, Sequence, SequenceHeader
from .scene import COUNTERS, Scene
from .scene_json import (  # the parts of a problem, written and read
    Where,
    action_from_json,
    action_line,
    action_to_json,
    body_from_json,
    body_to_json,
    heard_from_json,
    heard_to_json,
    object_from_json,
    object_to_json,
    offset_field,
    world_from_json,
    world_to_json,
)
from .storage import atomic_output
from .textfiles import (
    SequenceFileError,
    is_header_line,
    iter_file_lines,
    read_file_text,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "SequenceFileError",
    "read_sequences",
    "read_sequence_text",
    "write_sequences",
    "sequence_to_lines",
    "object_to_json",
    "object_from_json",
    "problem_to_json",
    "problem_from_json",
    "action_to_json",
    "action_from_json",
    "action_line",
    "body_to_json",
    "body_from_json",
    "heard_to_json",
    "heard_from_json",
    "timing_to_json",
    "timing_from_json",
    "CompactProblems",
    "read_headers",
    "write_sequence_lines",
    "ProblemLines",
    "Continued",
    "problem_from_line",
]

FORMAT = "rcss-fakeserver/sequence"
FORMAT_VERSION = 1

_KINDS = ("flag", "goal", "line", "ball", "player")
_COUNTERS = COUNTERS


# ------------------------------------------------------------------------------ problems


def problem_to_json(p: Problem, step: int) -> dict:
    out: dict = {
        "kind": "problem",
        "step": step,
        "role": p.role,
        "time": p.time,
        "play_mode": p.play_mode,
        "see": None if p.scene.objects is None else [object_to_json(o) for o in p.scene.objects],
        "body": body_to_json(p.scene.body),
    }
    if p.scene.heard:
        out["hear"] = [heard_to_json(h) for h in p.scene.heard]
    if p.answer is not None:
        out["answer"] = action_to_json(p.answer)
    out.update(timing_to_json(p))
    if p.world is not None:
        out["world"] = world_to_json(p.world)
    return out


#: the recording's timing, as cases and problems both carry it (``docs/sequences.md``)
TIMING_FIELDS = ("see_offset_ms", "clock_stopped", "cycle_ms", "since_init_ms", "answer_offset_ms")


def timing_to_json(x) -> dict:
    """The timing fields of a case or a problem that say something."""
    out: dict = {}
    for key in ("see_offset_ms", "cycle_ms", "since_init_ms", "answer_offset_ms"):
        v = getattr(x, key)
        if v is not None:
            out[key] = v
    if x.clock_stopped:
        out["clock_stopped"] = True
    return out


def timing_from_json(obj: dict, where: Where, field: str) -> dict:
    """The timing fields, checked, as keyword arguments of a case or a problem."""
    stopped = obj.get("clock_stopped", False)
    if not isinstance(stopped, bool):
        where.fail(f"{field}.clock_stopped", f"expected true or false, got {json.dumps(stopped)}")
    since = where.number(obj, "since_init_ms", field, optional=True)
    if since is not None and since < 0:
        where.fail(f"{field}.since_init_ms", f"expected a time after the init, got {since}")
    cycle = where.number(obj, "cycle_ms", field, optional=True)
    if cycle is not None and not 1.0 <= cycle <= 10000.0:
        where.fail(f"{field}.cycle_ms", f"expected 1 <= cycle_ms <= 10000, got {cycle}")
    answer = where.number(obj, "answer_offset_ms", field, optional=True)
    if answer is not None and not 0.0 <= answer <= 10000.0:
        where.fail(f"{field}.answer_offset_ms", f"expected 0 <= answer_offset_ms <= 10000, got {answer}")
    return {
        "see_offset_ms": offset_field(where, obj, field, "see_offset_ms", 0.0),
        "clock_stopped": stopped,
        "cycle_ms": cycle,
        "since_init_ms": since,
        "answer_offset_ms": answer,
    }


def problem_from_json(obj, where: Where, expected_step: int, field: str | None = None) -> Problem:
    """A problem from its JSON, checked (``field``: what an error names it, by default
    ``problems[STEP]``)."""
    field = field or f"problems[{expected_step}]"
    obj = where.mapping(obj, field)
    if obj.get("kind") != "problem":
        where.fail(f"{field}.kind", f'expected "problem", got {json.dumps(obj.get("kind"))}')
    step = where.integer(obj, "step", field)
    if step != expected_step:
        where.fail(f"{field}.step", f"expected {expected_step}, got {step}")
    known = {
        "kind",
        "step",
        "role",
        "time",
        "play_mode",
        "see",
        "body",
        "hear",
        "answer",
        "world",
        *TIMING_FIELDS,
    }
    unknown = set(obj) - known
    if unknown:
        where.fail(f"{field}.{sorted(unknown)[0]}", "unknown field")
    see = obj.get("see")
    if see is not None and not isinstance(see, list):
        where.fail(f"{field}.see", "expected a list of objects or null")
    objects = (
        None
        if see is None
        else tuple(object_from_json(o, where, f"{field}.see[{i}]") for i, o in enumerate(see))
    )
    if "body" not in obj:
        where.fail(f"{field}.body", "missing")
    hear = obj.get("hear") or []
    if not isinstance(hear, list):
        where.fail(f"{field}.hear", "expected a list")
    scene = Scene(
        objects,
        body_from_json(obj["body"], where, f"{field}.body"),
        tuple(heard_from_json(h, where, f"{field}.hear[{i}]") for i, h in enumerate(hear)),
    )
    answer = obj.get("answer")
    return Problem(
        scene=scene,
        time=where.integer(obj, "time", field, optional=True, default=0),
        play_mode=where.string(obj, "play_mode", field, optional=True, default="play_on"),
        role=where.string(obj, "role", field, optional=True, choices=ROLES, default="target"),
        answer=None if answer is None else action_from_json(answer, where, f"{field}.answer"),
        **timing_from_json(obj, where, field),
        world=None if obj.get("world") is None else world_from_json(obj["world"], where, f"{field}.world"),
    )


# ------------------------------------------------------------------------------ headers

_HEADER_FIELDS = (
    "id",
    "made_by",
    "alpha",
    "source_case",
    "target",
    "team",
    "side",
    "unum",
    "goalie",
    "version",
    "start_play_mode",
    "timing",
)


def header_to_json(h: SequenceHeader, n_problems: int) -> dict:
    out: dict = {"kind": "sequence", "format": FORMAT, "format_version": FORMAT_VERSION}
    for key in _HEADER_FIELDS:
        v = getattr(h, key)
        if v is not None and v is not False:
            out[key] = v
    out["problems"] = n_problems
    if h.extra:
        out["extra"] = dict(h.extra)
    return out


def header_from_json(obj, where: Where) -> tuple[SequenceHeader, int | None]:
    obj = where.mapping(obj, "header")
    if obj.get("kind") != "sequence":
        where.fail("header.kind", f'expected "sequence", got {json.dumps(obj.get("kind"))}')
    if obj.get("format") != FORMAT:
        where.fail(
            "header.format", f"expected {json.dumps(FORMAT)}, got {json.dumps(obj.get('format'))}"
        )
    fv = obj.get("format_version")
    if fv != FORMAT_VERSION:
        where.fail(
            "header.format_version",
            f"this reader knows version {FORMAT_VERSION}, got {json.dumps(fv)}",
        )
    known = {"kind", "format", "format_version", "problems", "extra", *_HEADER_FIELDS}
    unknown = set(obj) - known
    if unknown:
        where.fail(f"header.{sorted(unknown)[0]}", "unknown field")
    extra = obj.get("extra") or {}
    where.mapping(extra, "header.extra")
    try:
        header = SequenceHeader(
            id=where.string(obj, "id", "header"),
            made_by=where.string(obj, "made_by", "header", optional=True, default="hand"),
            alpha=where.number(obj, "alpha", "header", optional=True),
            source_case=where.string(obj, "source_case", "header", optional=True),
            target=where.string(obj, "target", "header", optional=True),
            team=where.string(obj, "team", "header", optional=True),
            side=where.string(obj, "side", "header", optional=True, choices=("l", "r")),
            unum=where.integer(obj, "unum", "header", optional=True),
            goalie=bool(obj.get("goalie", False)),
            version=where.integer(obj, "version", "header", optional=True),
            start_play_mode=where.string(obj, "start_play_mode", "header", optional=True),
            timing=where.string(
                obj,
                "timing",
                "header",
                optional=True,
                choices=("follow", "recorded"),
                default="follow",
            ),
            extra=tuple(sorted(extra.items())),
        )
    except ValueError as exc:
        where.fail("header", str(exc))
    if header.unum is not None and not 1 <= header.unum <= 11:
        where.fail("header.unum", f"expected 1..11, got {header.unum}")
    n = obj.get("problems")
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 0):
        where.fail("header.problems", f"expected a count, got {json.dumps(n)}")
    return header, n


# ------------------------------------------------------------------------------ files


def sequence_to_lines(seq: Sequence, lines: ProblemLines | None = None) -> Iterator[str]:
    """A sequence's lines: its header, then its problems (``lines``: what makes them, to
    share between sequences that show the same scenes)."""
    yield _json(header_to_json(seq.header, len(seq.problems))).decode("utf-8")
    lines = lines or ProblemLines()
    for i, p in enumerate(seq.problems):
        yield lines.line(p, i)


class ProblemLines:
    """Problems' lines with orjson (a fifth of ``json.dumps``'s time; the same values read
    back: floats in their shortest round-trip form, text as UTF-8), the JSON of a scene's
    objects and body made once each while it lives (a campaign shows one case in several
    conditions, its scene the same object each time). A value JSON cannot hold (a NaN,
    which orjson would write as null) is refused."""

    def __init__(self) -> None:
        self._made: dict[int, tuple] = {}  # id -> (the value kept alive, its JSON)

    def _fragment(self, value, make):
        made = self._made.get(id(value))
        if made is None:
            made = self._made[id(value)] = (value, orjson.Fragment(_json(make(value))))
        return made[1]

    def line(self, p: Problem, step: int) -> str:
        objects = p.scene.objects
        out: dict = {
            "kind": "problem",
            "step": step,
            "role": p.role,
            "time": p.time,
            "play_mode": p.play_mode,
            "see": None if objects is None else self._fragment(objects, _objects_json),
            "body": self._fragment(p.scene.body, body_to_json),
        }
        if p.scene.heard:
            out["hear"] = [heard_to_json(h) for h in p.scene.heard]
        if p.answer is not None:
            out["answer"] = action_to_json(p.answer)
        out.update(timing_to_json(p))
        if p.world is not None:
            out["world"] = world_to_json(p.world)
        return _json(out).decode("utf-8")


def _json(obj) -> bytes:
    """orjson's JSON of ``obj``, which writes a NaN or an infinity as null: where the text
    has a null, the value is looked through for one (and refused)."""
    text = orjson.dumps(obj)
    if b"null" in text and _has_nan(obj):
        raise ValueError("a problem holds a NaN or an infinity: JSON has neither")
    return text


def _objects_json(objects) -> list:
    return [object_to_json(o) for o in objects]


def _has_nan(x) -> bool:
    if isinstance(x, float):
        return x != x or x in (math.inf, -math.inf)
    if isinstance(x, dict):
        return any(_has_nan(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return any(_has_nan(v) for v in x)
    return False


def write_sequences(path: Path, sequences: Iterable[Sequence]) -> int:
    """Write one or more sequences to one file (each a header followed by its problems)."""
    lines = ProblemLines()
    return write_sequence_lines(path, (sequence_to_lines(seq, lines) for seq in sequences))


def write_sequence_lines(path: Path, sequences: Iterable[Iterable[str]]) -> int:
    """Write sequences already made into their lines (:func:`sequence_to_lines`, a header
    then its problems), whole or not at all: the old file, or none, on a failure."""
    n = 0
    with atomic_output(path) as fh:
        for lines in sequences:
            for line in lines:
                fh.write(line + "\n")
            n += 1
    return n


class CompactProblems(collections.abc.Sequence):
    """A sequence's problems held as their (checked) JSON lines, decoded when asked for: a
    daemon with 150,000 problems queued holds each in about 1.5 KB instead of its objects
    (about 10 KB). The last few decoded are kept (a cycle asks for the same problem many
    times); each line was read once already, so decoding it again cannot fail."""

    __slots__ = ("_lines", "_path", "_first_line", "_recent")

    _KEEP = 8

    def __init__(self, lines: list[bytes], path: str, first_line: list[int]) -> None:
        self._lines = lines
        self._path = path
        self._first_line = first_line  # the file line of each problem, for messages
        self._recent: dict[int, Problem] = {}

    def __len__(self) -> int:
        return len(self._lines)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self[k] for k in range(*i.indices(len(self))))
        if i < 0:
            i += len(self)
        p = self._recent.get(i)
        if p is None:
            if not 0 <= i < len(self):
                raise IndexError(i)
            # orjson: the line was checked by json when it was read, and this decode is on
            # the daemon's per-cycle path (4x faster for a recorded problem's line)
            obj = orjson.loads(self.raw_line(i))
            p = problem_from_json(obj, Where(self._path, self._first_line[i]), i)
            if len(self._recent) >= self._KEEP:
                del self._recent[next(iter(self._recent))]
            self._recent[i] = p
        return p

    def raw_line(self, i: int) -> bytes:
        """Problem ``i``'s checked line as UTF-8 bytes (where a subclass keeps it)."""
        return self._lines[i]

    def line(self, i: int) -> str:
        """Problem ``i``'s JSON line as it was read and checked (its ``step`` is ``i``): what a
        case log keeps of the problem, without encoding it again."""
        return self.raw_line(i).decode("utf-8")

    def __eq__(self, other) -> bool:
        return tuple(self) == tuple(other)

    def __hash__(self) -> int:
        return hash(tuple(self._lines))

    def __repr__(self) -> str:
        return f"CompactProblems({len(self)} problems from {self._path})"


@attrs.frozen
class Continued:
    """Where a part of a sequence file begins inside a sequence (:func:`read_sequence_text`
    reading a part, as compiling workers each read one of a large file): that sequence's
    header, the problems before the part, what its header line said of its count (checked
    by whoever joins the parts), and the header's line number."""

    header: SequenceHeader
    before: int
    expected: int | None = None
    header_line: int = 0


def read_sequence_text(
    text: str,
    path: str = "<inline>",
    compact: bool | int = False,
    compiler=None,
    *,
    first_line: int = 1,
    continues: Continued | None = None,
    goes_on: bool = False,
) -> list[Sequence]:
    """Parse sequence file content (one or more sequences). ``compact``: each sequence's
    problems are held as their JSON lines (:class:`CompactProblems`), every line checked as
    it is read; a number N: the sequences that begin after N problems were held decoded
    (a large file of many sequences: the first ones decoded, the rest as lines).
    ``compiler``: for the sequences held as lines, ``compiler(header)`` is given each
    problem as it is read (``add(line number, line, problem)``) and holds them
    (``finish()``), instead of :class:`CompactProblems`.

    A part of a file (``first_line``: its first line's number there): ``continues`` says
    it begins inside a sequence (its first problems are that sequence's, numbered from
    ``continues.before``), ``goes_on`` that its last sequence goes on in the next part; the
    count a header line says is checked for a sequence that begins and ends in the text
    (whoever joins the parts checks the others)."""
    budget = (0 if compact else None) if isinstance(compact, bool) else int(compact)
    decoded = 0
    as_lines = budget is not None and budget <= 0
    sequences: list[Sequence] = []
    header: SequenceHeader | None = None
    expected: int | None = None
    problems: list = []  # Problem, or (as_lines) the problem's line as bytes
    line_numbers: list[int] = []
    header_line = 0
    building = None  # the compiler of the sequence being read
    before = 0  # problems of the sequence being read that came before this text
    if continues is not None:
        header, expected, header_line, before = continues.header, None, continues.header_line, continues.before
        building = compiler(header) if as_lines and compiler is not None else None

    def close(lineno: int) -> None:
        nonlocal decoded
        if header is None:
            return
        if lineno == 0 and goes_on:
            pass  # it goes on in the next part (one that began in the part before has
            # no count here: whoever joins the parts checks it)
        elif expected is not None and expected != before + len(problems):
            raise SequenceFileError(
                path,
                header_line,
                "header.problems",
                f"says {expected} problems, the file has {before + len(problems)}",
            )
        if as_lines and building is not None:
            held = building.finish()
        elif as_lines:
            held = CompactProblems(problems, path, line_numbers)
        else:
            held = tuple(problems)
        sequences.append(Sequence(header, held))
        if not as_lines:
            decoded += len(problems)

    for lineno, raw in enumerate(text.splitlines(), first_line):
        if not raw.strip():
            continue
        where = Where(path, lineno)
        obj = _decode(raw, where)
        if isinstance(obj, dict) and obj.get("kind") == "sequence":
            close(lineno)
            as_lines = budget is not None and decoded >= budget
            header, expected = header_from_json(obj, where)
            header_line = lineno
            problems, line_numbers, before = [], [], 0
            building = compiler(header) if as_lines and compiler is not None else None
            continue
        if header is None:
            where.fail("header", "the file must start with a sequence header line")
        try:
            problem = problem_from_json(obj, where, before + len(problems))
        except ValueError as exc:
            if isinstance(exc, SequenceFileError):
                raise
            where.fail(f"problems[{before + len(problems)}]", str(exc))
        if building is not None:
            building.add(lineno, raw.strip(), problem)
            problems.append(None)  # counted; the compiler holds it
        elif as_lines:
            problems.append(raw.strip().encode("utf-8"))  # checked: decoded again when asked for
            line_numbers.append(lineno)
        else:
            problems.append(problem)
    if header is None:
        raise SequenceFileError(path, first_line, "header", "empty file: no sequence header")
    close(0)
    return sequences


def problem_from_line(line: str, path: str, lineno: int, step: int) -> Problem:
    """One problem line read and checked (``step``: the problem's index in its sequence)."""
    where = Where(path, lineno)
    return problem_from_json(_decode(line, where), where, step)


def _decode(raw: str, where: Where):
    """A line's JSON: orjson's (a third of json's time), json's where orjson refuses it (its
    message names the column, and it reads what orjson does not: integers past 64 bits,
    NaN); the values are the same either way."""
    try:
        return orjson.loads(raw)
    except orjson.JSONDecodeError:
        try:
            return json.loads(raw)
        except json.JSONDecodeError as exc:
            where.fail("line", f"not JSON: {exc.msg} at column {exc.colno}")


def read_headers(path: Path) -> list[SequenceHeader]:
    """The sequence headers of a file, parsing only its header lines (:func:`line_kind`);
    a file that cannot be read that way is read whole, which says what is wrong with it."""
    path = Path(path)
    headers: list[SequenceHeader] = []
    try:
        for lineno, raw in iter_file_lines(path):
            if is_header_line(raw):
                obj = json.loads(raw)
                headers.append(header_from_json(obj, Where(str(path), lineno))[0])
    except (SequenceFileError, json.JSONDecodeError):
        headers = []
    return headers or [s.header for s in read_sequences(path)]


def read_sequences(path: Path, compact: bool | int = False) -> list[Sequence]:
    path = Path(path)
    return read_sequence_text(read_file_text(path), str(path), compact)
