"""The sequence file: JSON lines, a versioned header, then one problem per line.

Documented in ``docs/sequences.md``. Every error names the file, the line and the field::

    seq.jsonl:3: problems[2].see[4].dist: expected a number or null, got "far"

Reading validates everything; writing produces exactly what reading accepts.
"""

from __future__ import annotations

import collections.abc
import functools
import json
import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import orjson

from .problem import ACTION_ARITY, BODY_ACTIONS, ROLES, Action, Problem, Sequence, SequenceHeader
from .scene import COUNTERS, BodySense, Heard, Scene, SeenObject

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
]

FORMAT = "rcss-fakeserver/sequence"
FORMAT_VERSION = 1

_KINDS = ("flag", "goal", "line", "ball", "player")
_COUNTERS = COUNTERS


class SequenceFileError(ValueError):
    """A bad sequence file: ``str()`` is ``file:line: field: what is wrong``."""

    def __init__(self, path: str, line: int, field: str, message: str) -> None:
        super().__init__(f"{path}:{line}: {field}: {message}" if line else f"{path}: {message}")
        self.path, self.line, self.field, self.reason = path, line, field, message


GZIP_MAGIC = b"\x1f\x8b"


def _cannot_read(name: str, exc: OSError) -> SequenceFileError:
    if isinstance(exc, IsADirectoryError):
        return SequenceFileError(name, 0, "file", "is a directory, not a file")
    text = exc.strerror or str(exc)
    return SequenceFileError(name, 0, "file", f"cannot read: {text[:1].lower() + text[1:]}")


def read_file_text(path: Path | str) -> str:
    """A text file's content, gzip or not (by its first bytes, whatever its name): one
    :class:`SequenceFileError` for a file that is missing, a folder, a gzip stream cut short
    or not UTF-8 (naming the line)."""
    name = str(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise _cannot_read(name, exc) from None
    if data[:2] == GZIP_MAGIC:
        import gzip
        import zlib

        try:
            data = gzip.decompress(data)
        except EOFError:
            raise SequenceFileError(name, 0, "file", "the gzip stream is cut short (a truncated file)") from None
        except (OSError, zlib.error) as exc:
            raise SequenceFileError(name, 0, "file", f"not a valid gzip file ({exc})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise SequenceFileError(
            name, line, "line", f"not UTF-8 text (byte 0x{data[exc.start]:02x}): a binary file?"
        ) from None


def read_json_file(path: Path | str):
    """A JSON file's value (a campaign's state, a report): :class:`SequenceFileError` naming
    the file and the line for one that is missing, cut short or not JSON."""
    text = read_file_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise SequenceFileError(
            str(path), exc.lineno, "json", f"not JSON: {exc.msg} at column {exc.colno} (a damaged file?)"
        ) from None


def iter_file_lines(path: Path | str) -> Iterator[tuple[int, str]]:
    """(line number, line) of a text file, gzip or not, read as it goes (a case log of
    100,000 records); the same errors as :func:`read_file_text`, raised where they are met."""
    import gzip
    import io

    name = str(path)
    try:
        raw = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise _cannot_read(name, exc) from None
    with raw:
        binary = gzip.GzipFile(fileobj=raw) if raw.peek(2)[:2] == GZIP_MAGIC else raw
        text = io.TextIOWrapper(binary, encoding="utf-8", newline=None)
        lineno = 0
        try:
            for lineno, line in enumerate(text, 1):  # noqa: B007 - read after the loop
                yield lineno, line
        except EOFError:
            raise SequenceFileError(
                name, 0, "file", f"the gzip stream is cut short after line {lineno} (a truncated file)"
            ) from None
        except UnicodeDecodeError:
            raise SequenceFileError(name, lineno + 1, "line", "not UTF-8 text: a binary file?") from None
        except OSError as exc:  # a gzip header that is no gzip's
            raise SequenceFileError(name, 0, "file", f"cannot read: {exc}") from None


class _Where:
    __slots__ = ("path", "line")

    def __init__(self, path: str, line: int) -> None:
        self.path, self.line = path, line

    def fail(self, field: str, message: str):
        raise SequenceFileError(self.path, self.line, field, message)

    def number(
        self, obj: dict, key: str, field: str, *, optional: bool = False, default=None
    ) -> float | None:
        if key not in obj or obj[key] is None:
            if optional:
                return default
            self.fail(f"{field}.{key}", "missing")
        v = obj[key]
        try:
            number = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None
        except OverflowError:  # an integer of hundreds of digits
            number = None
        if number is None or not math.isfinite(number):
            self.fail(
                f"{field}.{key}",
                f"expected a number{' or null' if optional else ''}, got {json.dumps(v)[:40]}",
            )
        return number

    def integer(self, obj: dict, key: str, field: str, *, optional: bool = False, default=None):
        if key not in obj or obj[key] is None:
            if optional:
                return default
            self.fail(f"{field}.{key}", "missing")
        v = obj[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(f"{field}.{key}", f"expected an integer, got {json.dumps(v)}")
        return v

    def string(
        self, obj: dict, key: str, field: str, *, optional: bool = False, choices=None, default=None
    ):
        if key not in obj or obj[key] is None:
            if optional:
                return default
            self.fail(f"{field}.{key}", "missing")
        v = obj[key]
        if not isinstance(v, str):
            self.fail(f"{field}.{key}", f"expected a string, got {json.dumps(v)}")
        if choices is not None and v not in choices:
            self.fail(
                f"{field}.{key}", f"expected one of {', '.join(choices)}, got {json.dumps(v)}"
            )
        return v

    def mapping(self, v, field: str) -> dict:
        if not isinstance(v, dict):
            self.fail(field, f"expected an object, got {json.dumps(v)[:40]}")
        return v


# ------------------------------------------------------------------------------ objects


def object_to_json(o: SeenObject) -> dict:
    out: dict = {"id": o.name}
    if o.dist is not None:
        out["dist"] = o.dist
    out["dir"] = o.dir
    for key in ("dist_chg", "dir_chg", "body", "head", "point_dir", "action"):
        v = getattr(o, key)
        if v is not None:
            out[key] = v
    return out


def _parse_id(text: str, where: _Where, field: str) -> dict:
    parts = text.split()
    if not parts or parts[0] not in _KINDS:
        where.fail(
            field,
            f"expected an object id such as 'flag r t' or 'player TeamA 2', got {json.dumps(text)}",
        )
    kind = parts[0]
    if len(parts) == 2 and parts[1] == "?":
        return {"kind": kind, "close": True}
    if kind != "player":
        return {"kind": kind, "marker": tuple(parts[1:])}
    out: dict = {"kind": "player"}
    if len(parts) >= 2:
        out["team"] = parts[1]
    if len(parts) >= 3:
        try:
            out["unum"] = int(parts[2])
        except ValueError:
            where.fail(field, f"bad uniform number in {json.dumps(text)}")
    if len(parts) == 4:
        if parts[3] != "goalie":
            where.fail(field, f"unexpected {parts[3]!r} in {json.dumps(text)}")
        out["goalie"] = True
    if len(parts) > 4:
        where.fail(field, f"too many words in {json.dumps(text)}")
    return out


#: integers within this take the fast path of :func:`object_from_json` (larger ones are
#: checked: one of hundreds of digits is beyond a float)
_BIG_INT = 10**300
#: a seen object's number fields (``dir`` required, the rest optional), and every field
_OBJECT_NUMBERS = ("dist", "dir", "dist_chg", "dir_chg", "body", "head", "point_dir")
_OBJECT_KEYS = frozenset(("id", *_OBJECT_NUMBERS, "action"))


@functools.lru_cache(maxsize=4096)
def _id_fields(text: str) -> tuple | None:
    """(kind, marker, team, unum, goalie, close) of a valid object id, or None: a pure
    function of the text, remembered (a game has about a hundred ids, read over and over)."""
    try:
        d = _parse_id(text, _Where("", 0), "id")
    except SequenceFileError:
        return None
    return (d["kind"], d.get("marker", ()), d.get("team"), d.get("unum"), d.get("goalie", False),
            d.get("close", False))


def object_from_json(obj, where: _Where, field: str) -> SeenObject:
    obj = where.mapping(obj, field)
    text = obj.get("id")
    ident = _id_fields(text) if type(text) is str else None
    if ident is None:  # the checked reader names what is wrong
        _parse_id(where.string(obj, "id", field), where, f"{field}.id")
    values = []
    get = obj.get
    for key in _OBJECT_NUMBERS:
        v = get(key)
        # a finite float or a float-sized int is taken as it is (v - v is NaN for an infinity
        # or a NaN), an optional one left out is None; anything else goes through the checked
        # reader, which names the field of a bad one (a problem has a dozen objects: this is
        # its hot path)
        t = type(v)
        if t is float and v - v == 0.0:
            values.append(v)
        elif t is int and -_BIG_INT < v < _BIG_INT:
            values.append(float(v))
        elif v is None and key != "dir":
            values.append(None)
        else:
            values.append(where.number(obj, key, field, optional=key != "dir"))
    action = where.string(obj, "action", field, optional=True, choices=("t", "k"))
    if (values[2] is None) != (values[3] is None):  # dist_chg, dir_chg
        where.fail(field, "dist_chg and dir_chg go together")
    if not _OBJECT_KEYS.issuperset(obj):
        unknown = set(obj) - _OBJECT_KEYS
        where.fail(f"{field}.{sorted(unknown)[0]}", "unknown field")
    # SeenObject's fields in order: the identity, then the numbers, then the action
    return SeenObject(*ident, *values, action)


# ------------------------------------------------------------------------------ body, hear


def body_to_json(b: BodySense) -> dict:
    out: dict = {
        "view_quality": b.view_quality,
        "view_width": b.view_width,
        "stamina": b.stamina,
        "effort": b.effort,
        "speed": b.speed,
    }
    for key in ("capacity", "speed_dir", "head_angle"):
        v = getattr(b, key)
        if v is not None:
            out[key] = v
    if b.counters:
        out["counters"] = dict(b.counters)
    for key in ("arm", "focus_target", "tackle", "collision", "foul", "focus_point"):
        v = getattr(b, key)
        if v is not None:
            out[key] = list(v)
    if b.focus_count is not None:
        out["focus_count"] = b.focus_count
    return out


def body_from_json(obj, where: _Where, field: str) -> BodySense:
    obj = where.mapping(obj, field)
    counters = obj.get("counters") or {}
    counters = where.mapping(counters, f"{field}.counters")
    for name, v in counters.items():
        if name not in _COUNTERS:
            where.fail(f"{field}.counters.{name}", "unknown counter")
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            where.fail(f"{field}.counters.{name}", f"expected a count, got {json.dumps(v)}")

    def seq(key, n, kinds):
        v = obj.get(key)
        if v is None:
            return None
        if not isinstance(v, list) or (n is not None and len(v) != n):
            where.fail(f"{field}.{key}", f"expected a list of {n} values, got {json.dumps(v)[:40]}")
        for x, k in zip(v, kinds * len(v), strict=False):
            if not isinstance(x, k) or isinstance(x, bool):
                where.fail(f"{field}.{key}", f"unexpected value {json.dumps(x)}")
        return tuple(v)

    known = {
        "view_quality",
        "view_width",
        "stamina",
        "effort",
        "speed",
        "capacity",
        "speed_dir",
        "head_angle",
        "counters",
        "arm",
        "focus_target",
        "focus_count",
        "tackle",
        "collision",
        "foul",
        "focus_point",
    }
    unknown = set(obj) - known
    if unknown:
        where.fail(f"{field}.{sorted(unknown)[0]}", "unknown field")
    return BodySense(
        view_quality=where.string(
            obj, "view_quality", field, optional=True, choices=("high", "low"), default="high"
        ),
        view_width=where.string(
            obj,
            "view_width",
            field,
            optional=True,
            choices=("narrow", "normal", "wide"),
            default="normal",
        ),
        stamina=where.number(obj, "stamina", field, optional=True, default=8000.0),
        effort=where.number(obj, "effort", field, optional=True, default=1.0),
        capacity=where.number(obj, "capacity", field, optional=True),
        speed=where.number(obj, "speed", field, optional=True, default=0.0),
        speed_dir=where.number(obj, "speed_dir", field, optional=True),
        head_angle=where.number(obj, "head_angle", field, optional=True),
        counters=tuple(sorted(counters.items())),
        arm=seq("arm", 5, ((int, float),)),
        focus_target=seq("focus_target", 2, ((str, int),)),
        focus_count=where.integer(obj, "focus_count", field, optional=True),
        tackle=seq("tackle", 2, (int,)),
        collision=seq("collision", None, (str,)),
        foul=seq("foul", 2, ((int, str),)),
        focus_point=seq("focus_point", 2, ((int, float),)),
    )


def heard_to_json(h: Heard) -> dict:
    out: dict = {"sender": h.sender}
    for key in ("message", "direction", "team", "unum", "offset_ms"):
        v = getattr(h, key)
        if v is not None:
            out[key] = v
    return out


def heard_from_json(obj, where: _Where, field: str) -> Heard:
    obj = where.mapping(obj, field)
    unknown = set(obj) - {"sender", "message", "direction", "team", "unum", "offset_ms"}
    if unknown:
        where.fail(f"{field}.{sorted(unknown)[0]}", "unknown field")
    return Heard(
        sender=where.string(obj, "sender", field),
        message=where.string(obj, "message", field, optional=True),
        direction=where.number(obj, "direction", field, optional=True),
        team=where.string(obj, "team", field, optional=True, choices=("our", "opp")),
        unum=where.integer(obj, "unum", field, optional=True),
        offset_ms=_offset(where, obj, field, "offset_ms", -1000.0),
    )


def _offset(where: _Where, obj: dict, field: str, key: str, low: float) -> float | None:
    """A time in the cycle in ms, ``low <= offset < 1000`` (None when not given)."""
    v = where.number(obj, key, field, optional=True)
    if v is not None and not low <= v < 1000:
        where.fail(f"{field}.{key}", f"expected {low:g} <= offset < 1000, got {v}")
    return v


#: how a non-finite argument is written (an agent may send ``(dash 1e309)``: strtod's inf)
#: the C string encoder json.dumps uses (ensure_ascii)
_json_str = json.encoder.encode_basestring_ascii

_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _arg_json(x: float):
    if math.isfinite(x):
        return x
    return "nan" if x != x else ("inf" if x > 0 else "-inf")


def action_to_json(a: Action) -> dict:
    out: dict = {"name": a.name, "args": [_arg_json(x) for x in a.args]}
    if a.others:
        out["others"] = [[n, list(args)] for n, args in a.others]
    return out


def _arg_text(x: float) -> str:
    if math.isfinite(x):
        return repr(x)  # what json.dumps writes for an int or a float
    return '"nan"' if x != x else ('"inf"' if x > 0 else '"-inf"')


def action_line(a: Action) -> str:
    """``json.dumps(action_to_json(a))`` (compact), spelt out: a case log writes two a record."""
    args = ",".join([_arg_text(x) for x in a.args])
    if not a.others:
        return f'{{"name":{_json_str(a.name)},"args":[{args}]}}'
    others = ",".join(
        f"[{_json_str(n)},[{','.join([_json_str(x) for x in xs])}]]" for n, xs in a.others
    )
    return f'{{"name":{_json_str(a.name)},"args":[{args}],"others":[{others}]}}'


def action_from_json(obj, where: _Where, field: str) -> Action:
    obj = where.mapping(obj, field)
    name = where.string(obj, "name", field, choices=BODY_ACTIONS)
    args = obj.get("args", [])
    if not isinstance(args, list) or not all(
        (isinstance(x, (int, float)) and not isinstance(x, bool)) or x in _NON_FINITE
        for x in args
    ):
        where.fail(f"{field}.args", f"expected a list of numbers, got {json.dumps(args)[:40]}")
    try:
        args = [_NON_FINITE[x] if isinstance(x, str) else float(x) for x in args]
    except OverflowError:
        where.fail(f"{field}.args", "a number beyond the double range")
    others = obj.get("others", [])
    if not isinstance(others, list):
        where.fail(f"{field}.others", "expected a list of [name, args] pairs")
    pairs = []
    for i, item in enumerate(others):
        if not (
            isinstance(item, list)
            and len(item) == 2
            and isinstance(item[0], str)
            and isinstance(item[1], list)
        ):
            where.fail(f"{field}.others[{i}]", "expected [name, [args...]]")
        pairs.append((item[0], tuple(item[1])))
    if len(args) not in ACTION_ARITY[name]:
        counts = " or ".join(str(n) for n in ACTION_ARITY[name])
        where.fail(f"{field}.args", f"{name} takes {counts} arguments, got {len(args)}")
    return Action(name, tuple(float(x) for x in args), tuple(pairs))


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


def timing_from_json(obj: dict, where: _Where, field: str) -> dict:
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
        "see_offset_ms": _offset(where, obj, field, "see_offset_ms", 0.0),
        "clock_stopped": stopped,
        "cycle_ms": cycle,
        "since_init_ms": since,
        "answer_offset_ms": answer,
    }


def problem_from_json(obj, where: _Where, expected_step: int) -> Problem:
    field = f"problems[{expected_step}]"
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


def header_from_json(obj, where: _Where) -> tuple[SequenceHeader, int | None]:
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


def sequence_to_lines(seq: Sequence) -> Iterator[str]:
    yield json.dumps(header_to_json(seq.header, len(seq.problems)), separators=(",", ":"))
    for i, p in enumerate(seq.problems):
        yield json.dumps(problem_to_json(p, i), separators=(",", ":"))


def write_sequences(path: Path, sequences: Iterable[Sequence]) -> int:
    """Write one or more sequences to one file (each a header followed by its problems)."""
    from .storage import atomic_output

    n = 0
    with atomic_output(path) as fh:  # whole or not at all: the old file, or none, on a failure
        for seq in sequences:
            for line in sequence_to_lines(seq):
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
            i += len(self._lines)
        p = self._recent.get(i)
        if p is None:
            if not 0 <= i < len(self._lines):
                raise IndexError(i)
            # orjson: the line was checked by json when it was read, and this decode is on
            # the daemon's per-cycle path (4x faster for a recorded problem's line)
            obj = orjson.loads(self._lines[i])
            p = problem_from_json(obj, _Where(self._path, self._first_line[i]), i)
            if len(self._recent) >= self._KEEP:
                del self._recent[next(iter(self._recent))]
            self._recent[i] = p
        return p

    def line(self, i: int) -> str:
        """Problem ``i``'s JSON line as it was read and checked (its ``step`` is ``i``): what a
        case log keeps of the problem, without encoding it again."""
        return self._lines[i].decode("utf-8")

    def __eq__(self, other) -> bool:
        return tuple(self) == tuple(other)

    def __hash__(self) -> int:
        return hash(tuple(self._lines))

    def __repr__(self) -> str:
        return f"CompactProblems({len(self)} problems from {self._path})"


def read_sequence_text(
    text: str, path: str = "<inline>", compact: bool | int = False
) -> list[Sequence]:
    """Parse sequence file content (one or more sequences). ``compact``: each sequence's
    problems are held as their JSON lines (:class:`CompactProblems`), every line checked as
    it is read; a number N: the sequences that begin after N problems were held decoded
    (a large file of many sequences: the first ones decoded, the rest as lines)."""
    budget = (0 if compact else None) if isinstance(compact, bool) else int(compact)
    decoded = 0
    as_lines = budget is not None and budget <= 0
    sequences: list[Sequence] = []
    header: SequenceHeader | None = None
    expected: int | None = None
    problems: list = []  # Problem, or (as_lines) the problem's line as bytes
    line_numbers: list[int] = []
    header_line = 0

    def close(lineno: int) -> None:
        nonlocal decoded
        if header is None:
            return
        if expected is not None and expected != len(problems):
            raise SequenceFileError(
                path,
                header_line,
                "header.problems",
                f"says {expected} problems, the file has {len(problems)}",
            )
        held = CompactProblems(problems, path, line_numbers) if as_lines else tuple(problems)
        sequences.append(Sequence(header, held))
        if not as_lines:
            decoded += len(problems)

    for lineno, raw in enumerate(text.splitlines(), 1):
        if not raw.strip():
            continue
        where = _Where(path, lineno)
        try:
            obj = json.loads(raw)
        except json.JSONDecodeError as exc:
            where.fail("line", f"not JSON: {exc.msg} at column {exc.colno}")
        if isinstance(obj, dict) and obj.get("kind") == "sequence":
            close(lineno)
            as_lines = budget is not None and decoded >= budget
            header, expected = header_from_json(obj, where)
            header_line = lineno
            problems, line_numbers = [], []
            continue
        if header is None:
            where.fail("header", "the file must start with a sequence header line")
        try:
            problem = problem_from_json(obj, where, len(problems))
        except ValueError as exc:
            if isinstance(exc, SequenceFileError):
                raise
            where.fail(f"problems[{len(problems)}]", str(exc))
        if as_lines:
            problems.append(raw.strip().encode("utf-8"))  # checked: decoded again when asked for
            line_numbers.append(lineno)
        else:
            problems.append(problem)
    if header is None:
        raise SequenceFileError(path, 1, "header", "empty file: no sequence header")
    close(0)
    return sequences


_KIND_PREFIXES = ('{"kind":"', '{"kind": "')


def line_kind(line: str) -> str | None:
    """What a line of a sequence (or problems, or case log) file is: its top-level
    ``kind`` (``sequence``, ``problem``...), or None for a blank line or one that is not a
    JSON object. The one place that decides: a line whose first key is ``kind`` (as this
    package writes every line) is told by that key without parsing the rest (the first key
    after ``{`` is a top-level key whatever follows); any other line is parsed."""
    text = line.strip()
    if not text:
        return None
    for prefix in _KIND_PREFIXES:
        if text.startswith(prefix):
            end = text.find('"', len(prefix))
            value = text[len(prefix) : end]
            if end > 0 and "\\" not in value:
                return value
    try:
        obj = json.loads(text)
    except ValueError:
        return None
    kind = obj.get("kind") if isinstance(obj, dict) else None
    return kind if isinstance(kind, str) else None


def is_header_line(line: str) -> bool:
    """Is this line a sequence's header (:func:`line_kind`)?"""
    return line_kind(line) == "sequence"


def read_headers(path: Path) -> list[SequenceHeader]:
    """The sequence headers of a file, parsing only its header lines (:func:`line_kind`);
    a file that cannot be read that way is read whole, which says what is wrong with it."""
    path = Path(path)
    headers: list[SequenceHeader] = []
    try:
        for lineno, raw in iter_file_lines(path):
            if is_header_line(raw):
                obj = json.loads(raw)
                headers.append(header_from_json(obj, _Where(str(path), lineno))[0])
    except (SequenceFileError, json.JSONDecodeError):
        headers = []
    return headers or [s.header for s in read_sequences(path)]


def read_sequences(path: Path, compact: bool | int = False) -> list[Sequence]:
    path = Path(path)
    return read_sequence_text(read_file_text(path), str(path), compact)
