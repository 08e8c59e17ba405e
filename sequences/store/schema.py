"""The columns of a stored case base (Apache Arrow), and case bases turned into them.

One row a case. The seen objects are a list column of structs (``see``: null when the cycle
had no see), as the JSON lines write them: the object's ``id`` text (``flag r t``, ``player
TeamA 2 goalie``, ``ball ?``) and its numbers; the body sense a struct (its counters a struct
of the nine counts), the hears a list of structs, the action a struct of its name, its
arguments and the other commands sent with it. Absent values are nulls. The search index's
columns (``index_slots``, ``index_features``, ``index_counts``, ``index_scene``) are computed when the store
is written (:mod:`sequences.store.index`).

:func:`casebase_table` is the one writer from case objects; :mod:`sequences.store.rows`
the one reader back to them.
"""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa

from ..cases.case import episode_fields
from ..cases.scene import COUNTERS
from .index import index_columns

__all__ = [
    "OBJECT_NUMBERS",
    "SCHEMA",
    "STORE_FORMAT",
    "STORE_VERSION",
    "INDEX_VERSION",
    "casebase_table",
    "cases_table",
    "episode_meta",
]

STORE_FORMAT = "rcss-fakeserver/casebase-arrow"
STORE_VERSION = 1
#: the search index's columns' layout (slots, features, counts); a store whose index is of
#: another version has it computed again when opened
INDEX_VERSION = 1
OBJECT_NUMBERS = ("dist", "dir", "dist_chg", "dir_chg", "body", "head", "point_dir")
F64, I32, STR = pa.float64(), pa.int32(), pa.string()

OBJECT = pa.struct(
    [pa.field("id", STR, nullable=False), *[pa.field(k, F64) for k in OBJECT_NUMBERS],
     pa.field("action", STR)]
)
BODY = pa.struct(
    [
        ("view_quality", STR),
        ("view_width", STR),
        ("stamina", F64),
        ("effort", F64),
        ("capacity", F64),
        ("speed", F64),
        ("speed_dir", F64),
        ("head_angle", F64),
        ("counters", pa.struct([(c, I32) for c in COUNTERS])),
        ("arm", pa.struct([("movable", I32), ("expires", I32), ("dist", F64), ("dir", F64), ("count", I32)])),
        ("focus_target", pa.struct([("side", STR), ("unum", I32)])),
        ("focus_count", I32),
        ("tackle", pa.struct([("expires", I32), ("count", I32)])),
        ("collision", pa.list_(STR)),
        ("foul", pa.struct([("charged", I32), ("card", STR)])),
        ("focus_point", pa.struct([("dist", F64), ("dir", F64)])),
    ]
)
HEARD = pa.struct(
    [("sender", STR), ("message", STR), ("direction", F64), ("team", STR), ("unum", I32), ("offset_ms", F64)]
)
ACTION = pa.struct(
    [("name", STR), ("args", pa.list_(F64)),
     ("others", pa.list_(pa.struct([("name", STR), ("args", pa.list_(STR))])))]
)
TIMING = ("see_offset_ms", "cycle_ms", "since_init_ms", "answer_offset_ms")
INDEX_FEATURES = 14
INDEX_COUNTS = 7
SCHEMA = pa.schema(
    [
        ("episode", STR),
        ("index", I32),
        ("time", I32),
        ("play_mode", STR),
        ("see", pa.list_(OBJECT)),
        ("body", BODY),
        ("hear", pa.list_(HEARD)),
        ("action", ACTION),
        *[(k, F64) for k in TIMING],
        ("clock_stopped", pa.bool_()),
        ("source", STR),
        ("index_slots", pa.list_(pa.int8())),
        ("index_features", pa.list_(F64, INDEX_FEATURES)),
        ("index_counts", pa.list_(pa.int16(), INDEX_COUNTS)),
        ("index_scene", pa.uint64()),
    ]
)


def episode_meta(e, start: int) -> dict:
    """An episode's line in the store's metadata (its cases are rows ``start`` on)."""
    return {**episode_fields(e), "game": e.game, "start": start, "cases": len(e.cases)}


def _int(v, what: str):
    if v is None:
        return None
    if isinstance(v, float) and v.is_integer():
        return int(v)
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"{what}: expected an integer, got {v!r}")
    return v


def _body_rows(bodies) -> list[dict]:
    rows = []
    for b in bodies:
        counts = dict(b.counters)
        arm, ft, tk, foul, fp = b.arm, b.focus_target, b.tackle, b.foul, b.focus_point
        rows.append(
            {
                "view_quality": b.view_quality,
                "view_width": b.view_width,
                "stamina": b.stamina,
                "effort": b.effort,
                "capacity": b.capacity,
                "speed": b.speed,
                "speed_dir": b.speed_dir,
                "head_angle": b.head_angle,
                "counters": {c: counts.get(c) for c in COUNTERS},
                "arm": None if arm is None else {
                    "movable": _int(arm[0], "arm"), "expires": _int(arm[1], "arm"),
                    "dist": float(arm[2]), "dir": float(arm[3]), "count": _int(arm[4], "arm")},
                "focus_target": None if ft is None else {"side": ft[0], "unum": _int(ft[1], "focus_target")},
                "focus_count": b.focus_count,
                "tackle": None if tk is None else {"expires": _int(tk[0], "tackle"), "count": _int(tk[1], "tackle")},
                "collision": None if b.collision is None else list(b.collision),
                "foul": None if foul is None else {"charged": _int(foul[0], "foul"), "card": foul[1]},
                "focus_point": None if fp is None else {"dist": float(fp[0]), "dir": float(fp[1])},
            }
        )
    return rows


def _objects_array(cases) -> pa.Array:
    """The ``see`` column."""
    offsets = [0]
    no_see = []
    ids: list[str] = []
    cols: list[list] = [[] for _ in OBJECT_NUMBERS]
    acts: list = []
    flat = []
    for c in cases:
        objs = c.scene.objects
        no_see.append(objs is None)
        if objs:
            flat.extend(objs)
        offsets.append(len(flat))
    for o in flat:
        ids.append(o.name)
        acts.append(o.action)
    for k, key in enumerate(OBJECT_NUMBERS):
        cols[k] = [getattr(o, key) for o in flat]
    values = pa.StructArray.from_arrays(
        [pa.array(ids, STR), *[pa.array(col, F64) for col in cols], pa.array(acts, STR)],
        fields=list(OBJECT),
    )
    see = pa.ListArray.from_arrays(
        pa.array(offsets, I32), values, type=pa.list_(OBJECT), mask=pa.array(no_see, pa.bool_())
    )
    return see


def _hear_array(cases) -> pa.Array:
    offsets = [0]
    rows = []
    for c in cases:
        for h in c.scene.heard:
            rows.append(
                {"sender": h.sender, "message": h.message, "direction": h.direction, "team": h.team,
                 "unum": h.unum, "offset_ms": h.offset_ms}
            )
        offsets.append(len(rows))
    return pa.ListArray.from_arrays(pa.array(offsets, I32), pa.array(rows, HEARD), type=pa.list_(HEARD))


def _action_array(cases) -> pa.Array:
    rows = [
        {
            "name": c.action.name,
            "args": [float(x) for x in c.action.args],
            "others": [{"name": n, "args": [str(x) for x in xs]} for n, xs in c.action.others],
        }
        for c in cases
    ]
    return pa.array(rows, ACTION)


def cases_table(cases, teams) -> pa.Table:
    """The store's table of ``cases`` (in row order); ``teams[i]`` is the observer's team of
    case ``i`` (its episode's), for the index's teammate and opponent counts."""
    cases = list(cases)
    see = _objects_array(cases)
    columns = {
        "episode": pa.array([c.episode for c in cases], STR),
        "index": pa.array([c.index for c in cases], I32),
        "time": pa.array([c.time for c in cases], I32),
        "play_mode": pa.array([c.play_mode for c in cases], STR),
        "see": see,
        "body": pa.array(_body_rows(c.scene.body for c in cases), BODY),
        "hear": _hear_array(cases),
        "action": _action_array(cases),
        **{k: pa.array([getattr(c, k) for c in cases], F64) for k in TIMING},
        "clock_stopped": pa.array([c.clock_stopped for c in cases], pa.bool_()),
        "source": pa.array([c.source for c in cases], STR),
    }
    columns.update(index_columns(see, teams))
    return pa.table(columns, schema=SCHEMA)


def casebase_table(cb, *, stamp=None) -> pa.Table:
    """The whole case base ``cb`` as one table, its episodes in the schema's metadata."""
    cases, teams, meta = [], [], []
    for e in cb.episodes:
        meta.append(episode_meta(e, len(cases)))
        cases.extend(e.cases)
        teams.extend([e.team] * len(e.cases))
    table = cases_table(cases, teams)
    return table.replace_schema_metadata(store_metadata(meta, stamp))


def store_metadata(episodes: list[dict], stamp=None) -> dict:
    """The schema metadata: the format, its versions, the episodes (the game setups once each)."""
    where: dict[str, int] = {}  # a game setup's text -> its place in "games"
    out = []
    for e in episodes:
        e = dict(e)
        if e["game"] is not None:
            e["game"] = where.setdefault(e["game"], len(where))
        out.append(e)
    games = list(where)
    text = {
        "format": STORE_FORMAT,
        "format_version": STORE_VERSION,
        "index_version": INDEX_VERSION,
        "episodes": out,
        "games": games,
        "source_stamp": None if stamp is None else [int(x) for x in np.asarray(stamp)],
    }
    return {b"rcss-fakeserver": json.dumps(text, separators=(",", ":")).encode()}
