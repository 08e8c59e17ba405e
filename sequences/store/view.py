"""What the nearest-case search reads of a case base: columns, not case objects.

:func:`index_view` gives, for the cases of a case base in order (its *positions*), the
prefilter's points, the slotless objects' counts and whether a see came, as numpy arrays;
and, for the candidates of one query, their slot positions (:meth:`IndexView.dense`) and
their slotless objects (:meth:`IndexView.residuals`), gathered from the flat object table.
A stored case base (:mod:`sequences.store.arrow`) gives its mapped index columns as they are; a
case base in memory is turned into the same columns first (one pass over its objects).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ..cases.case import CaseBase
from ..cases.scene import SeenObject, object_type
from ..cases.scene_json import id_fields
from .arrow import stored_rows
from .index import dense_xy, index_columns, mix
from .schema import SCHEMA, cases_table
from .slots import SLOTS

__all__ = ["IndexView", "index_view"]

_KEEP = 1 << 16  # candidates' slotless objects kept made
#: groups of alike cases up to which the slot positions are held dense (float64 and a mask,
#: 1,020 bytes a group: 267 MB at most), computed when the view is made; beyond, gathered
#: from the object table for each query's candidates (slower by a millisecond or more)
DENSE_GROUPS = 1 << 18


class _Part:
    """One record batch's arrays, as the search reads them."""

    def __init__(self, batch: pa.RecordBatch, teams: list, current: bool) -> None:
        see = batch.column("see")
        if not current:  # an index of another version: computed again from the objects
            cols = index_columns(see, teams)
            slots, feats, counts = cols["index_slots"], cols["index_features"], cols["index_counts"]
            scene = cols["index_scene"]
        else:
            slots, feats = batch.column("index_slots"), batch.column("index_features")
            counts, scene = batch.column("index_counts"), batch.column("index_scene")
        self.offsets = see.offsets.to_numpy()
        values = see.values
        self.values = values.flatten() if values.offset else [values.field(i) for i in range(values.type.num_fields)]
        self.names = [f.name for f in values.type]
        self.slots = slots.values.to_numpy()
        self.features = feats.values.to_numpy().reshape(-1, 14)
        self.counts = counts.values.to_numpy().reshape(-1, 7)
        self.has_see = see.is_valid().to_numpy(zero_copy_only=False)
        self.scene = scene.to_numpy()
        self.held = None

    def hold(self) -> None:
        """Keep the objects' distances, directions and identities as numpy arrays (18 bytes
        an object), for a case base small enough to keep its slot positions dense."""
        enc = pc.dictionary_encode(self.child("id"))
        self.held = (
            self.child("dist").to_numpy(zero_copy_only=False),
            self.child("dir").to_numpy(zero_copy_only=False),
            enc.indices.to_numpy(zero_copy_only=False),
            [id_fields(t) for t in enc.dictionary.to_pylist()],
        )

    def numbers(self, obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The distances and directions of the objects at flat rows ``obj``."""
        if self.held is not None:
            return self.held[0][obj], self.held[1][obj]
        take = pa.array(obj)
        return (pc.take(self.child("dist"), take).to_numpy(zero_copy_only=False),
                pc.take(self.child("dir"), take).to_numpy(zero_copy_only=False))

    def child(self, name: str) -> pa.Array:
        return self.values[self.names.index(name)]


def _scored_objects(p: _Part, obj: np.ndarray) -> list[SeenObject]:
    """The objects at flat rows ``obj`` with what the similarity reads of them (identity,
    distance, direction; the rest left out): the search scores them and gives them to no one."""
    if p.held is not None:
        dist, direction, codes, idents = p.held
        d = dist[obj]
        return [SeenObject(*idents[c], None if x != x else x, a)
                for c, x, a in zip(codes[obj].tolist(), d.tolist(), direction[obj].tolist(), strict=True)]
    take = pa.array(obj)
    ids = pc.take(p.child("id"), take).to_pylist()
    dist = pc.take(p.child("dist"), take).to_pylist()
    direction = pc.take(p.child("dir"), take).to_pylist()
    return [SeenObject(*id_fields(t), d, a) for t, d, a in zip(ids, dist, direction, strict=True)]


def _ranges(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The indices of ranges ``lo[k]:hi[k]`` concatenated, and each one's ``k``."""
    lengths = hi - lo
    total = int(lengths.sum())
    owner = np.repeat(np.arange(len(lo)), lengths)
    first = np.cumsum(lengths) - lengths
    return lo[owner] + (np.arange(total) - first[owner]), owner


class _RowCases(Sequence):
    """The cases at store rows ``rows``, made when asked."""

    __slots__ = ("store", "rows")

    def __init__(self, store, rows: np.ndarray) -> None:
        self.store, self.rows = store, rows

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self.store.case(int(r)) for r in self.rows[i]]
        return self.store.case(int(self.rows[i]))


class _Teams(Sequence):
    __slots__ = ("names", "codes")

    def __init__(self, names: list, codes: np.ndarray) -> None:
        self.names, self.codes = names, codes

    def __len__(self) -> int:
        return len(self.codes)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self.names[c] for c in self.codes[i]]
        return self.names[self.codes[i]]


class IndexView:
    def __init__(self, parts: list[_Part], part_of: np.ndarray, local: np.ndarray, cases, teams,
                 whole: bool = False) -> None:
        """``whole``: the positions are every row of the parts, in order."""
        self.parts, self.part_of, self.local = parts, part_of, local
        self.cases, self.teams = cases, teams
        if whole and len(parts) == 1:
            p = parts[0]  # the whole of one file: its mapped columns as they are
            self.features, self.counts, self.has_see, scene = p.features, p.counts, p.has_see, p.scene
        else:
            order = None if whole else np.argsort(part_of, kind="stable")
            masks = None if whole else [order[part_of[order] == k] for k in range(len(parts))]

            def gather(name):
                if whole:  # every row of the store in order: the parts one after another
                    return np.concatenate([getattr(p, name) for p in parts])
                out = np.empty((len(local), *getattr(parts[0], name).shape[1:]), dtype=getattr(parts[0], name).dtype)
                for k, p in enumerate(parts):
                    out[masks[k]] = getattr(p, name)[local[masks[k]]]
                return out

            self.features, self.counts, self.has_see = gather("features"), gather("counts"), gather("has_see")
            scene = gather("scene")
        self._residual: dict[int, dict] = {}
        self._group(scene)

    def _group(self, scene: np.ndarray) -> None:
        """Cases alike for the search (the same see, the same observer's team) in groups: the
        search scores a group's first case (its representative) and gives the group's cases
        in order. ``rep[g]`` the first position of group g, ``group_of[p]`` a position's
        group, ``members[start[g]:start[g + 1]]`` its positions in order."""
        codes = self.teams.codes
        key = mix(np.asarray(scene, dtype=np.uint64) ^ mix(np.asarray(codes, dtype=np.uint64) + np.uint64(7)))
        _u, first, inverse = np.unique(key, return_index=True, return_inverse=True)
        order = np.argsort(first, kind="stable")  # groups numbered by their first position
        renumber = np.empty_like(order)
        renumber[order] = np.arange(len(order))
        self.rep = first[order].astype(np.int64)
        self.group_of = renumber[inverse.ravel()].astype(np.int64)
        self.members = np.argsort(self.group_of, kind="stable").astype(np.int64)
        self.start = np.concatenate([[0], np.cumsum(np.bincount(self.group_of, minlength=len(self.rep)))]).astype(np.int64)
        self._xy = self._seen = None
        if 0 < len(self.rep) <= DENSE_GROUPS:
            for p in self.parts:
                p.hold()
            dense = np.concatenate([self.dense(self.rep[s : s + 8192]) for s in range(0, len(self.rep), 8192)])
            self._seen = ~np.isnan(dense[:, :, 0])
            self._xy = np.nan_to_num(dense, copy=False)

    def slot_xy(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The slot positions (0 where not seen) of the cases at positions ``idx``, and the
        mask of the seen ones: held dense for a case base of up to :data:`DENSE_GROUPS`
        groups, else gathered."""
        if self._xy is not None:
            g = self.group_of[idx]
            return self._xy[g], self._seen[g]
        dense = self.dense(idx)
        return np.nan_to_num(dense, copy=False), ~np.isnan(dense[:, :, 0])

    def group_members(self, g: int) -> np.ndarray:
        return self.members[self.start[g] : self.start[g + 1]]

    def __len__(self) -> int:
        return len(self.local)

    def _objects(self, idx: np.ndarray, want_slotted: bool):
        """Per part: (positions' places in idx, flat object indices, their owner in idx)."""
        if len(self.parts) == 1:
            groups = [(0, np.arange(len(idx)))]
        else:
            part = self.part_of[idx]
            order = np.argsort(part, kind="stable")
            cuts = np.flatnonzero(np.diff(part[order])) + 1
            groups = [(int(part[c[0]]), c) for c in np.split(order, cuts) if len(c)]
        for k, sel in groups:
            p = self.parts[k]
            rows = self.local[idx[sel]]
            obj, owner = _ranges(p.offsets[rows], p.offsets[rows + 1])
            keep = (p.slots[obj] >= 0) if want_slotted else (p.slots[obj] < 0)
            yield p, obj[keep], sel[owner[keep]]

    def dense(self, idx: np.ndarray) -> np.ndarray:
        """(K, S, 2): the slot positions of the cases at positions ``idx`` (NaN: not seen)."""
        idx = np.asarray(idx, dtype=np.int64)
        out = np.full((len(idx), len(SLOTS), 2), np.nan)
        for p, obj, owner in self._objects(idx, True):
            dist, direction = p.numbers(obj)
            dense_xy(p.slots[obj].astype(np.int64), dist, direction, owner, len(idx), out)
        return out

    def residuals(self, idx: np.ndarray) -> list[dict]:
        """For each position of ``idx``: its slotless objects by type (players, close objects,
        second sightings), as :class:`sequences.cases.scene.SeenObject` values."""
        idx = np.asarray(idx, dtype=np.int64)
        out: list = [self._residual.get(int(i)) for i in idx]
        missing = np.array([k for k, r in enumerate(out) if r is None], dtype=np.int64)
        if len(missing):
            for k in missing:
                out[k] = {}
            for p, obj, owner in self._objects(idx[missing], False):
                objs = _scored_objects(p, obj) if len(obj) else []
                for o, w in zip(objs, owner.tolist(), strict=True):
                    k = int(missing[w])
                    out[k].setdefault(object_type(o, self.teams[int(idx[k])]), []).append(o)
            if len(self._residual) > _KEEP:
                self._residual.clear()
            for k in missing:
                self._residual[int(idx[k])] = out[k]
        return out


def index_view(cb: CaseBase) -> IndexView:
    found = stored_rows(cb)
    if found is not None:
        store, rows = found
        starts = store.starts
        part_of = np.searchsorted(starts, rows, side="right") - 1
        local = rows - starts[part_of]
        names = sorted({e["team"] for e in store.episodes}, key=str)
        code = {t: i for i, t in enumerate(names)}
        per_row = np.zeros(store.rows, dtype=np.int32)
        for e in store.episodes:
            per_row[e["start"] : e["start"] + e["cases"]] = code[e["team"]]
        parts = []
        for seg in store.segments:
            teams = None
            if not store.index_current:
                teams = [names[c] for c in per_row[seg.row0 : seg.row0 + seg.batch.num_rows]]
            parts.append(_Part(seg.batch, teams, store.index_current))
        whole = len(rows) == store.rows and bool(np.array_equal(rows, np.arange(store.rows)))
        return IndexView(parts, part_of.astype(np.int64), local, _RowCases(store, rows), _Teams(names, per_row[rows]),
                         whole)
    cases, teams = [], []
    for e in cb.episodes:
        cases.extend(e.cases)
        teams.extend([e.team] * len(e.cases))
    batch = cases_table(cases, teams).combine_chunks().to_batches()
    if not batch:

        batch = [pa.RecordBatch.from_pylist([], schema=SCHEMA)]
    n = len(cases)
    names = sorted(set(teams), key=str)
    code = {t: i for i, t in enumerate(names)}
    return IndexView([_Part(batch[0], teams, True)], np.zeros(n, np.int64), np.arange(n, dtype=np.int64), cases,
                     _Teams(names, np.array([code[t] for t in teams], dtype=np.int32)), whole=True)
