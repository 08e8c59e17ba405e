"""Case objects from the store's columns, made only for the rows asked for.

:func:`cases_from_table` turns a slice of the table (a few rows, an episode, a whole base)
into :class:`sequences.case.Case` values, column by column (one conversion a column, not a
Python call a field); :func:`objects_from` makes the seen objects of chosen flat object rows
(the search scores players that way without making their cases).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from .case import Case
from .problem import Action
from .scene import COUNTERS, BodySense, Heard, Scene, SeenObject
from .scene_json import _id_fields
from .store_schema import OBJECT_NUMBERS, TIMING

__all__ = ["cases_from_table", "objects_from"]


def objects_from(values: pa.StructArray) -> list[SeenObject]:
    """The seen objects of a struct array of the ``see`` column's values, in order."""
    ids = values.field("id").to_pylist()
    nums = [values.field(k).to_pylist() for k in OBJECT_NUMBERS]
    acts = values.field("action").to_pylist()
    out = []
    for i, text in enumerate(ids):
        ident = _id_fields(text)
        out.append(SeenObject(*ident, *(col[i] for col in nums), acts[i]))
    return out


def _list_offsets(arr: pa.ListArray) -> tuple[np.ndarray, pa.Array]:
    offs = arr.offsets.to_numpy()
    lo, hi = int(offs[0]), int(offs[-1])
    return offs - lo, arr.values.slice(lo, hi - lo)


def _tuple(d: dict | None, keys) -> tuple | None:
    return None if d is None else tuple(d[k] for k in keys)


def _bodies(body: pa.StructArray) -> list[BodySense]:
    cols = {f.name: body.field(f.name) for f in body.type}
    plain = {k: cols[k].to_pylist() for k in (
        "view_quality", "view_width", "stamina", "effort", "capacity", "speed", "speed_dir",
        "head_angle", "focus_count")}
    counters = [cols["counters"].field(c).to_pylist() for c in COUNTERS]
    rare = {k: cols[k].to_pylist() for k in ("arm", "focus_target", "tackle", "collision", "foul", "focus_point")}
    out = []
    for i in range(len(body)):
        out.append(
            BodySense(
                view_quality=plain["view_quality"][i],
                view_width=plain["view_width"][i],
                stamina=plain["stamina"][i],
                effort=plain["effort"][i],
                capacity=plain["capacity"][i],
                speed=plain["speed"][i],
                speed_dir=plain["speed_dir"][i],
                head_angle=plain["head_angle"][i],
                counters=tuple(sorted((c, col[i]) for c, col in zip(COUNTERS, counters, strict=True) if col[i] is not None)),
                arm=_tuple(rare["arm"][i], ("movable", "expires", "dist", "dir", "count")),
                focus_target=_tuple(rare["focus_target"][i], ("side", "unum")),
                focus_count=plain["focus_count"][i],
                tackle=_tuple(rare["tackle"][i], ("expires", "count")),
                collision=None if rare["collision"][i] is None else tuple(rare["collision"][i]),
                foul=_tuple(rare["foul"][i], ("charged", "card")),
                focus_point=_tuple(rare["focus_point"][i], ("dist", "dir")),
            )
        )
    return out


def _hears(hear: pa.ListArray) -> list[tuple[Heard, ...]]:
    offs, values = _list_offsets(hear)
    rows = values.to_pylist()
    hs = [Heard(r["sender"], r["message"], r["direction"], r["team"], r["unum"], r["offset_ms"]) for r in rows]
    return [tuple(hs[offs[i] : offs[i + 1]]) for i in range(len(hear))]


def _actions(action: pa.StructArray) -> list[Action]:
    out = []
    for a in action.to_pylist():
        out.append(
            Action(a["name"], tuple(a["args"]), tuple((o["name"], tuple(o["args"])) for o in a["others"]))
        )
    return out


def cases_from_table(t: pa.Table | pa.RecordBatch) -> list[Case]:
    """The cases of the rows of ``t`` (a slice of a store's table), in order."""
    if isinstance(t, pa.Table):
        t = t.combine_chunks().to_batches()[0] if t.num_rows else None
        if t is None:
            return []
    n = t.num_rows
    see = t.column("see")
    offs, values = _list_offsets(see)
    objects = objects_from(values)
    valid = see.is_valid().to_pylist()
    bodies = _bodies(t.column("body"))
    hears = _hears(t.column("hear"))
    actions = _actions(t.column("action"))
    plain = {k: t.column(k).to_pylist() for k in ("episode", "index", "time", "play_mode", *TIMING, "clock_stopped", "source")}
    out = []
    for i in range(n):
        objs = tuple(objects[offs[i] : offs[i + 1]]) if valid[i] else None
        out.append(
            Case(
                Scene(objs, bodies[i], hears[i]),
                actions[i],
                plain["time"][i],
                plain["episode"][i],
                plain["index"][i],
                plain["play_mode"][i],
                see_offset_ms=plain["see_offset_ms"][i],
                clock_stopped=bool(plain["clock_stopped"][i]),
                cycle_ms=plain["cycle_ms"][i],
                since_init_ms=plain["since_init_ms"][i],
                answer_offset_ms=plain["answer_offset_ms"][i],
                source=plain["source"][i],
            )
        )
    return out
