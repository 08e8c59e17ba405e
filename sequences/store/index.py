"""The search index's columns, computed from the ``see`` column without a loop over cases.

Per object, its slot (:data:`sequences.store.slots.SLOTS`: the ball, the goals, the flags, the
lines) or -1 when it has none (players, close objects, a second sighting of a slot in the
same see, which the similarity pairs as the rest); per case, the prefilter's point (the
agent's pose fitted to its flags, the ball, the goals, the player counts: what
``sequences.store.search._features`` computes for one scene) and the count of slotless objects of
each of the seven types. All of it numpy over the flat object table.
"""

from __future__ import annotations

import functools
import hashlib

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ..cases.scene_json import id_fields
from .similarity import CAP, TYPE_WEIGHTS
from .slots import FLAG_XY, SLOT_INDEX, SLOTS

__all__ = ["index_columns", "object_codes", "dense_xy", "features", "mix", "scene_hashes"]

#: a kind's place among the types of ``index_counts`` (``sequences.store.slots.ALL_TYPES``: the
#: slot types, then teammate, opponent, unknown player)
_KIND_TYPE = {"ball": 0, "goal": 1, "flag": 2, "line": 3}
_CHUNK = 1 << 15  # cases a dense block holds (32,768 x 60 slots x 2 doubles: 31 MB)


@functools.lru_cache(maxsize=65536)
def _id_code(text: str) -> tuple[int, int, str | None]:
    """(slot or -1, kind's type or -1 for a player, the player's team) of an object id."""
    ident = id_fields(text)
    if ident is None:
        raise ValueError(f"bad object id {text!r}")
    kind, marker, team, _unum, _goalie, close = ident
    if kind == "player":
        return -1, -1, team
    slot = -1 if close else SLOT_INDEX.get((kind, *marker), -1)
    return slot, _KIND_TYPE[kind], None


def object_codes(enc: pa.DictionaryArray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """For each object id of ``enc`` (the ids dictionary-encoded): its slot (-1: none), its
    kind's type (-1: a player), the code of its team (-1: none) in the returned team list."""
    codes = enc.indices.to_numpy(zero_copy_only=False)
    slot, kind, team = [], [], []
    teams: dict[str, int] = {}
    for text in enc.dictionary.to_pylist():
        s, k, t = _id_code(text)
        slot.append(s)
        kind.append(k)
        team.append(-1 if t is None else teams.setdefault(t, len(teams)))
    def as_arr(v, dt):
        return (np.asarray(v, dtype=dt)[codes] if len(v) else np.zeros(0, dt))
    return as_arr(slot, np.int16), as_arr(kind, np.int8), as_arr(team, np.int32), list(teams)


_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser over uint64 arrays (wrapping)."""
    x = np.asarray(x, dtype=np.uint64)
    with np.errstate(over="ignore"):
        x = (x ^ (x >> np.uint64(30))) * _M1
        x = (x ^ (x >> np.uint64(27))) * _M2
    return x ^ (x >> np.uint64(31))


@functools.lru_cache(maxsize=65536)
def _text_hash(text: str) -> int:
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "little")


def scene_hashes(enc: pa.DictionaryArray, dist: np.ndarray, direction: np.ndarray, offsets: np.ndarray,
                 case_of: np.ndarray, has_see: np.ndarray) -> np.ndarray:
    """A 64-bit hash a case of what the similarity reads of its see (each object's id,
    distance and direction, in order; whether a see came): cases with equal hashes and equal
    observer teams score alike against any query, so the search scores one of them (``enc``:
    the objects' ids, dictionary-encoded)."""
    table = np.array([_text_hash(t) for t in enc.dictionary.to_pylist()] or [0], dtype=np.uint64)
    idh = table[enc.indices.to_numpy(zero_copy_only=False)] if len(enc) else np.zeros(0, np.uint64)
    place = (np.arange(len(case_of)) - offsets[case_of]).astype(np.uint64) if len(case_of) else np.zeros(0, np.uint64)
    d = np.where(np.isnan(dist), -1.0, dist + 0.0).view(np.uint64)  # + 0.0: -0.0 is 0.0
    a = (direction + 0.0).view(np.uint64)
    with np.errstate(over="ignore"):
        h = mix(idh ^ mix(d + np.uint64(1)) ^ mix(a + np.uint64(2)) ^ mix(place + np.uint64(3)))
        cs = np.concatenate([np.zeros(1, np.uint64), np.cumsum(h, dtype=np.uint64)])
        per = cs[offsets[1:]] - cs[offsets[:-1]]
        n = np.diff(offsets).astype(np.uint64)
        return mix(per ^ mix(n + (has_see.astype(np.uint64) << np.uint64(40))))


def _first_sightings(case_of: np.ndarray, slot: np.ndarray) -> np.ndarray:
    """``slot`` with -1 for every object whose slot was seen before in the same case."""
    out = slot.copy()
    has = np.flatnonzero(slot >= 0)
    if not len(has):
        return out
    key = case_of[has].astype(np.int64) * 64 + slot[has]
    order = np.argsort(key, kind="stable")  # by key, then by place in the see
    k = key[order]
    repeat = np.zeros(len(k), dtype=bool)
    repeat[1:] = k[1:] == k[:-1]
    out[has[order[repeat]]] = -1
    return out


def _numbers(values: pa.StructArray, name: str) -> np.ndarray:
    return values.field(name).to_numpy(zero_copy_only=False)  # null -> NaN


def dense_xy(slots: np.ndarray, dist: np.ndarray, direction: np.ndarray, case_of: np.ndarray, n: int,
             out: np.ndarray | None = None) -> np.ndarray:
    """(n, S, 2): each case's slotted objects in the agent's frame (NaN: not seen); written
    into ``out`` when given."""
    S = len(SLOTS)
    xy = np.full((n, S, 2), np.nan) if out is None else out
    m = slots >= 0
    d = np.where(np.isnan(dist[m]), CAP, dist[m])
    a = np.radians(direction[m])
    xy[case_of[m], slots[m], 0] = d * np.cos(a)
    xy[case_of[m], slots[m], 1] = d * np.sin(a)
    return xy


def features(xy: np.ndarray, has_see: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The prefilter's points of the cases (``sequences.store.search._features``, vectorised)."""
    w = TYPE_WEIGHTS
    n = len(xy)
    f = np.zeros((n, 14))
    nl = len(FLAG_XY)
    rel = xy[:, 1 : 1 + nl]
    mask = ~np.isnan(rel[:, :, 0]) & ~np.isnan(FLAG_XY[None, :, 0])
    m = mask.sum(axis=1)
    ok = m >= 2
    safe = np.where(m > 0, m, 1)[:, None]
    r = np.where(mask[:, :, None], rel, 0.0)
    g = np.where(mask[:, :, None], np.nan_to_num(FLAG_XY)[None], 0.0)
    rm = r.sum(axis=1) / safe
    gm = g.sum(axis=1) / safe
    rc = np.where(mask[:, :, None], r - rm[:, None], 0.0)
    gc = np.where(mask[:, :, None], g - gm[:, None], 0.0)
    cross = (rc[:, :, 0] * gc[:, :, 1] - rc[:, :, 1] * gc[:, :, 0]).sum(axis=1)
    dot = (rc * gc).sum(axis=(1, 2))
    h = np.arctan2(cross, dot)
    c, s = np.cos(h), np.sin(h)
    # rot = rm @ [[c, s], [-s, c]]
    x = gm[:, 0] - (rm[:, 0] * c - rm[:, 1] * s)
    y = gm[:, 1] - (rm[:, 0] * s + rm[:, 1] * c)
    wf = w["flag"]
    f[:, 0:4] = np.where(ok[:, None], np.stack([x / CAP * wf, y / CAP * wf, c * wf, s * wf], 1), 0.0)
    f[:, 4] = np.where(ok, 0.0, wf)
    for k, (slot, wt) in enumerate(
        ((0, w["ball"]), (SLOT_INDEX[("goal", "l")], w["goal"]), (SLOT_INDEX[("goal", "r")], w["goal"]))
    ):
        p = xy[:, slot]
        seen = ~np.isnan(p[:, 0])
        f[:, 5 + 2 * k] = np.where(seen, p[:, 0] / CAP * wt, 1.5 * wt)
        f[:, 6 + 2 * k] = np.where(seen, p[:, 1] / CAP * wt, -1.5 * wt)
    for k, t in enumerate(("teammate", "opponent", "unknown player")):
        f[:, 11 + k] = counts[:, 4 + k] / 4.0 * w[t]
    none = ~has_see
    f[none] = 0.0
    f[none, 13] = 10.0
    return f


def index_columns(see: pa.ListArray, teams) -> dict[str, pa.Array]:
    """``index_slots``, ``index_features``, ``index_counts`` and ``index_scene`` for the ``see`` column of a
    table whose case ``i`` is observed by a player of ``teams[i]``."""
    n = len(see)
    has_see = see.is_valid().to_numpy(zero_copy_only=False)
    offsets = see.offsets.to_numpy()
    start = int(offsets[0]) if n else 0
    values = see.values.slice(start, int(offsets[-1]) - start) if n else see.values
    offsets = offsets - start
    lengths = np.diff(offsets)
    case_of = np.repeat(np.arange(n, dtype=np.int64), lengths)
    ids = pc.dictionary_encode(values.field("id"))  # once: the slots and the scene hashes read it
    slot, kind, team, team_names = object_codes(ids)
    slot = _first_sightings(case_of, slot)
    # each object's type: its kind's, or for a player teammate / opponent / unknown
    vocab = {t: i for i, t in enumerate(team_names)}
    own = np.array([vocab.get(t, -2) if t is not None else -3 for t in teams] or [0], dtype=np.int32)[:n]
    own_of = own[case_of] if n else own[:0]
    typ = np.where(
        kind >= 0,
        kind,
        np.where((team < 0) | (own_of == -3), 6, np.where(team == own_of, 4, 5)),
    ).astype(np.int64)
    res = slot < 0
    counts = np.bincount(case_of[res] * 7 + typ[res], minlength=n * 7).reshape(n, 7)
    dist, direction = _numbers(values, "dist"), _numbers(values, "dir")
    feats = np.zeros((n, 14))
    for lo in range(0, n, _CHUNK):
        hi = min(n, lo + _CHUNK)
        a, b = offsets[lo], offsets[hi]
        xy = dense_xy(slot[a:b], dist[a:b], direction[a:b], case_of[a:b] - lo, hi - lo)
        feats[lo:hi] = features(xy, has_see[lo:hi], counts[lo:hi])
    mask = pa.array(~has_see, pa.bool_())
    scene = scene_hashes(ids, dist, direction, offsets, case_of, has_see)
    return {
        "index_scene": pa.array(scene, pa.uint64()),
        "index_slots": pa.ListArray.from_arrays(
            pa.array(offsets.astype(np.int32)), pa.array(slot.astype(np.int8)),
            type=pa.list_(pa.int8()), mask=mask,
        ),
        "index_features": pa.FixedSizeListArray.from_arrays(pa.array(feats.ravel()), 14),
        "index_counts": pa.FixedSizeListArray.from_arrays(
            pa.array(counts.astype(np.int16).ravel()), 7
        ),
    }
