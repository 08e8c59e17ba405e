"""The JSON of a scene's parts, as sequence files, case bases and case logs write them: seen
objects, the body, what was heard, actions; and :class:`Where`, the reader's place (file,
line) that every error names. Reading validates each field; writing gives what reading
accepts (``docs/sequences.md``)."""

from __future__ import annotations

import functools
import json
import math

from .problem import ACTION_ARITY, BODY_ACTIONS, Action, WorldScript
from .scene import COUNTERS, BodySense, Heard, SeenObject
from .textfiles import SequenceFileError

_KINDS = ("flag", "goal", "line", "ball", "player")
_COUNTERS = COUNTERS


class Where:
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


def _parse_id(text: str, where: Where, field: str) -> dict:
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
def id_fields(text: str) -> tuple | None:
    """(kind, marker, team, unum, goalie, close) of a valid object id, or None: a pure
    function of the text, remembered (a game has about a hundred ids, read over and over)."""
    try:
        d = _parse_id(text, Where("", 0), "id")
    except SequenceFileError:
        return None
    return (d["kind"], d.get("marker", ()), d.get("team"), d.get("unum"), d.get("goalie", False),
            d.get("close", False))


def object_from_json(obj, where: Where, field: str) -> SeenObject:
    obj = where.mapping(obj, field)
    text = obj.get("id")
    ident = id_fields(text) if type(text) is str else None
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


def body_from_json(obj, where: Where, field: str) -> BodySense:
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


def heard_from_json(obj, where: Where, field: str) -> Heard:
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
        offset_ms=offset_field(where, obj, field, "offset_ms", -1000.0),
    )


def offset_field(where: Where, obj: dict, field: str, key: str, low: float) -> float | None:
    """A time in the cycle in ms, ``low <= offset < 1000`` (None when not given)."""
    v = where.number(obj, key, field, optional=True)
    if v is not None and not low <= v < 1000:
        where.fail(f"{field}.{key}", f"expected {low:g} <= offset < 1000, got {v}")
    return v


#: how a non-finite argument is written (an agent may send ``(dash 1e309)``: strtod's inf)
#: the C string encoder json.dumps uses (ensure_ascii)
_json_str = json.encoder.encode_basestring_ascii

_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def non_finite(text: str) -> float:
    """An action argument written as text (``"inf"``, ``"-inf"``, ``"nan"``) as its float."""
    return _NON_FINITE[text]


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


def action_from_json(obj, where: Where, field: str) -> Action:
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


# ------------------------------------------------------------------------------ worlds


def world_to_json(w: WorldScript) -> dict:
    """A closed-loop step's world (``Problem.world``) as JSON: the observer's pose and
    velocity, and each object's identity, position, velocity and body direction (null where
    not seen)."""
    return {
        "pose": list(w.pose),
        "v": list(w.v),
        "objects": [object_to_json(o) for o in w.objects],
        "xy": [list(p) for p in w.xy],
        "vel": [list(p) for p in w.vel],
        "body": list(w.body),
    }


def _numbers(where: Where, v, field: str, n: int | None, optional: bool = False) -> tuple:
    if not isinstance(v, list) or (n is not None and len(v) != n):
        what = f"a list of {n} numbers" if n is not None else "a list of numbers"
        where.fail(field, f"expected {what}, got {json.dumps(v)[:40]}")
    out = []
    for i, x in enumerate(v):
        if x is None and optional:
            out.append(None)
            continue
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            where.fail(f"{field}[{i}]", f"expected a number, got {json.dumps(x)[:40]}")
        out.append(float(x))
    return tuple(out)


def world_from_json(obj, where: Where, field: str) -> WorldScript:
    """A world script from its JSON, checked (every list as long as ``objects``)."""
    obj = where.mapping(obj, field)
    unknown = set(obj) - {"pose", "v", "objects", "xy", "vel", "body"}
    if unknown:
        where.fail(f"{field}.{sorted(unknown)[0]}", "unknown field")
    if "pose" not in obj:
        where.fail(f"{field}.pose", "missing")
    pose = _numbers(where, obj["pose"], f"{field}.pose", 4)
    v = _numbers(where, obj.get("v", [0.0, 0.0]), f"{field}.v", 2)
    objects = obj.get("objects", [])
    if not isinstance(objects, list):
        where.fail(f"{field}.objects", "expected a list of objects")
    seen = tuple(object_from_json(o, where, f"{field}.objects[{i}]") for i, o in enumerate(objects))
    n = len(seen)
    for key in ("xy", "vel"):
        rows = obj.get(key, [])
        if not isinstance(rows, list) or len(rows) != n:
            where.fail(f"{field}.{key}", f"expected {n} positions, one an object")
    xy = tuple(_numbers(where, p, f"{field}.xy[{i}]", 2) for i, p in enumerate(obj.get("xy", [])))
    vel = tuple(_numbers(where, p, f"{field}.vel[{i}]", 2) for i, p in enumerate(obj.get("vel", [])))
    body = _numbers(where, obj.get("body", []), f"{field}.body", n, optional=True)
    return WorldScript(pose, v, seen, xy, vel, body)
