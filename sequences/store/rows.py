"""Case objects from the store's columns, made only for the rows asked for.

:func:`cases_from_table` turns a slice of the table (a few rows, an episode, a whole base)
into :class:`sequences.cases.case.Case` values: the case columns turned into Python values in one
conversion, then the values made of them.
"""

from __future__ import annotations

import pyarrow as pa

from ..cases.case import Case
from ..cases.problem import Action
from ..cases.scene import BodySense, Heard, Scene, SeenObject
from ..cases.scene_json import id_fields
from .schema import TIMING

__all__ = ["cases_from_table"]


_CASE_COLUMNS = ("episode", "index", "time", "play_mode", "see", "body", "hear", "action",
                 *TIMING, "clock_stopped", "source")
_ARM = ("movable", "expires", "dist", "dir", "count")


def _tuple(d: dict | None, keys) -> tuple | None:
    return None if d is None else tuple(d[k] for k in keys)


def _body(b: dict) -> BodySense:
    counts = b["counters"]
    return BodySense(
        view_quality=b["view_quality"],
        view_width=b["view_width"],
        stamina=b["stamina"],
        effort=b["effort"],
        capacity=b["capacity"],
        speed=b["speed"],
        speed_dir=b["speed_dir"],
        head_angle=b["head_angle"],
        counters=tuple(sorted((c, v) for c, v in counts.items() if v is not None)) if counts else (),
        arm=_tuple(b["arm"], _ARM),
        focus_target=_tuple(b["focus_target"], ("side", "unum")),
        focus_count=b["focus_count"],
        tackle=_tuple(b["tackle"], ("expires", "count")),
        collision=None if b["collision"] is None else tuple(b["collision"]),
        foul=_tuple(b["foul"], ("charged", "card")),
        focus_point=_tuple(b["focus_point"], ("dist", "dir")),
    )


def _object(o: dict) -> SeenObject:
    return SeenObject(*id_fields(o["id"]), o["dist"], o["dir"], o["dist_chg"], o["dir_chg"], o["body"],
                      o["head"], o["point_dir"], o["action"])


def cases_from_table(t: pa.Table | pa.RecordBatch) -> list[Case]:
    """The cases of the rows of ``t`` (a slice of a store's table), in order: the case
    columns as Python values in one conversion, then the values made of them."""
    out = []
    for r in t.select(list(_CASE_COLUMNS)).to_pylist():
        see = r["see"]
        a = r["action"]
        out.append(
            Case(
                Scene(
                    None if see is None else tuple(_object(o) for o in see),
                    _body(r["body"]),
                    tuple(Heard(h["sender"], h["message"], h["direction"], h["team"], h["unum"], h["offset_ms"])
                          for h in r["hear"]),
                ),
                Action(a["name"], tuple(a["args"]), tuple((o["name"], tuple(o["args"])) for o in a["others"])),
                r["time"],
                r["episode"],
                r["index"],
                r["play_mode"],
                see_offset_ms=r["see_offset_ms"],
                clock_stopped=bool(r["clock_stopped"]),
                cycle_ms=r["cycle_ms"],
                since_init_ms=r["since_init_ms"],
                answer_offset_ms=r["answer_offset_ms"],
                source=r["source"],
            )
        )
    return out
