"""A binary cache of a case base: numpy arrays beside the JSON-lines file (``CB.jsonl.npz``).

The JSON file stays the truth: the cache records the file's size and modification time and is
rebuilt whenever they differ. Seen objects (most of a case base) are columns of numbers and
small string tables; body sense, hear and action, one short JSON text per case. Loading 150,000
cases from the cache takes a fraction of parsing and validating the JSON lines.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path

import numpy as np

from .case import Case, CaseBase, Episode, case_to_json, read_casebase
from .problem import Action
from .scene import BodySense, Heard, Scene, SeenObject
from .storage import atomic_output

__all__ = ["load_casebase", "save_cache", "load_cache", "cache_path"]

_KINDS = ("flag", "goal", "line", "ball", "player")
_VALUES = ("dist", "dir", "dist_chg", "dir_chg", "body", "head", "point_dir")
_ACTIONS = (None, "t", "k")


def cache_path(path: Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".npz")


def _stamp(path: Path) -> np.ndarray:
    st = Path(path).stat()
    return np.array([st.st_size, st.st_mtime_ns], dtype=np.int64)


def save_cache(path: Path, cb: CaseBase) -> Path:
    markers: dict[str, int] = {}
    teams: dict[str, int] = {"": 0}
    kinds, marker_ids, team_ids, unums, flags, values, acts = [], [], [], [], [], [], []
    offsets = [0]
    rest = []
    case_episode = []
    for ei, e in enumerate(cb.episodes):
        for c in e.cases:
            objs = c.scene.objects
            if objs is not None:
                for o in objs:
                    kinds.append(_KINDS.index(o.kind))
                    marker_ids.append(markers.setdefault(" ".join(o.marker), len(markers)))
                    team_ids.append(
                        teams.setdefault(o.team or "", len(teams)) if o.team is not None else -1
                    )
                    unums.append(-1 if o.unum is None else o.unum)
                    flags.append(int(o.goalie) | (int(o.close) << 1))
                    values.append(
                        [math.nan if getattr(o, k) is None else getattr(o, k) for k in _VALUES]
                    )
                    acts.append(_ACTIONS.index(o.action))
            offsets.append(len(kinds))
            d = case_to_json(c)
            d.pop("see")
            d["has_see"] = objs is not None
            rest.append(json.dumps(d, separators=(",", ":")))
            case_episode.append(ei)
    heads = [
        json.dumps(
            {
                "id": e.id,
                "team": e.team,
                "side": e.side,
                "unum": e.unum,
                "version": e.version,
                "source": e.source,
                "game": e.game,
            }
        )
        for e in cb.episodes
    ]
    out = cache_path(path)
    with atomic_output(out, "wb") as fh:  # a half-written cache is never left to be read
        _savez(fh, path, heads, case_episode, rest, offsets, kinds, marker_ids, markers,
               team_ids, teams, unums, flags, values, acts)
    return out


def _savez(fh, path, heads, case_episode, rest, offsets, kinds, marker_ids, markers,
           team_ids, teams, unums, flags, values, acts) -> None:
    np.savez(
        fh,
        stamp=_stamp(path),
        episodes=np.array(heads, dtype=object).astype(str),
        case_episode=np.array(case_episode, dtype=np.int32),
        rest=np.array(rest, dtype=object).astype(str) if rest else np.array([], dtype=str),
        offsets=np.array(offsets, dtype=np.int64),
        kind=np.array(kinds, dtype=np.int8),
        marker=np.array(marker_ids, dtype=np.int32),
        markers=np.array(list(markers) or [""], dtype=str),
        team=np.array(team_ids, dtype=np.int32),
        teams=np.array(list(teams), dtype=str),
        unum=np.array(unums, dtype=np.int8),
        flags=np.array(flags, dtype=np.int8),
        values=np.array(values, dtype=np.float64).reshape(-1, len(_VALUES)),
        action=np.array(acts, dtype=np.int8),
    )


def _body(d: dict) -> BodySense:
    return BodySense(
        view_quality=d.get("view_quality", "high"),
        view_width=d.get("view_width", "normal"),
        stamina=d.get("stamina", 8000.0),
        effort=d.get("effort", 1.0),
        capacity=d.get("capacity"),
        speed=d.get("speed", 0.0),
        speed_dir=d.get("speed_dir"),
        head_angle=d.get("head_angle"),
        counters=tuple(sorted((d.get("counters") or {}).items())),
        arm=None if d.get("arm") is None else tuple(d["arm"]),
        focus_target=None if d.get("focus_target") is None else tuple(d["focus_target"]),
        focus_count=d.get("focus_count"),
        tackle=None if d.get("tackle") is None else tuple(d["tackle"]),
        collision=None if d.get("collision") is None else tuple(d["collision"]),
        foul=None if d.get("foul") is None else tuple(d["foul"]),
        focus_point=None if d.get("focus_point") is None else tuple(d["focus_point"]),
    )


def load_cache(path: Path) -> CaseBase | None:
    """The case base from its cache, or None when there is no up-to-date cache."""
    cpath = cache_path(path)
    if not cpath.exists():
        return None
    with np.load(cpath, allow_pickle=False) as z:
        if not np.array_equal(z["stamp"], _stamp(path)):
            return None
        data = {k: z[k] for k in z.files}
    objects = _cached_objects(data)
    offsets = data["offsets"].tolist()
    heads = [json.loads(h) for h in data["episodes"].tolist()]
    per_episode: list[list] = [[] for _ in heads]
    for ci, (text, ei) in enumerate(
        zip(data["rest"].tolist(), data["case_episode"].tolist(), strict=True)
    ):
        d = json.loads(text)
        objs = tuple(objects[offsets[ci] : offsets[ci + 1]]) if d["has_see"] else None
        per_episode[ei].append(_cached_case(d, objs))
    return CaseBase(
        tuple(
            Episode(
                h["id"],
                tuple(cases),
                h["team"],
                h["side"],
                h["unum"],
                h["version"],
                h["source"],
                h.get("game"),
            )
            for h, cases in zip(heads, per_episode, strict=True)
        )
    )


def _cached_objects(data) -> list[SeenObject]:
    """Every seen object of the cache, in case order."""
    markers = [tuple(m.split()) for m in data["markers"].tolist()]
    teams = data["teams"].tolist()
    kind = data["kind"].tolist()
    marker = data["marker"].tolist()
    team = data["team"].tolist()
    unum = data["unum"].tolist()
    flags = data["flags"].tolist()
    cols = [data["values"][:, k].tolist() for k in range(len(_VALUES))]
    dist, dirs, dchg, dirchg, body, head, point = (
        [x if x == x else None for x in col]
        for col in cols  # NaN (x != x) is "not seen"
    )
    act = data["action"].tolist()
    return [
        SeenObject(
            _KINDS[kind[i]],
            markers[marker[i]],
            None if team[i] < 0 else teams[team[i]],
            None if unum[i] < 0 else unum[i],
            bool(flags[i] & 1),
            bool(flags[i] & 2),
            dist[i],
            dirs[i],
            dchg[i],
            dirchg[i],
            body[i],
            head[i],
            point[i],
            _ACTIONS[act[i]],
        )
        for i in range(len(kind))
    ]


def _cached_case(d: dict, objs) -> Case:
    """A case from its cached fields (``d``) and its seen objects."""
    a = d["action"]
    action = Action(
        a["name"],
        tuple(a.get("args", ())),
        tuple((n, tuple(x)) for n, x in a.get("others", ())),
    )
    hear = tuple(
        Heard(
            h["sender"],
            h.get("message"),
            h.get("direction"),
            h.get("team"),
            h.get("unum"),
            h.get("offset_ms"),
        )
        for h in d.get("hear", ())
    )
    return Case(
        Scene(objs, _body(d["body"]), hear),
        action,
        d["time"],
        d["episode"],
        d["index"],
        d.get("play_mode", "play_on"),
        **{k: d.get(k) for k in ("see_offset_ms", "cycle_ms", "since_init_ms", "answer_offset_ms", "source")},
        clock_stopped=d.get("clock_stopped", False),
    )


def load_casebase(path: Path, cache: bool = True) -> CaseBase:
    """Read a case base, from its binary cache when that is up to date (writing the cache
    when it is not). A cache that cannot be read (truncated, of another layout) is passed
    over and written again."""
    path = Path(path)
    if cache and path.is_file():
        try:
            cb = load_cache(path)
        except Exception:  # noqa: BLE001 - any damage to a cache: read the JSON lines instead
            cb = None
        if cb is not None:
            return cb
    cb = read_casebase(path)
    if cache:
        with contextlib.suppress(OSError):  # a read-only place: the JSON file is enough
            save_cache(path, cb)
    return cb
