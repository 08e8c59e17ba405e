"""Nearest-case search over a case base: the same answer as brute force, fast.

Two stages:

1. **Prefilter** on fixed-length scene features, with a k-d tree (``scipy.spatial.cKDTree``)
   giving the ``candidates`` nearest points:
   the agent's pose estimated from the named flags it sees (a 2-D Procrustes fit of the seen,
   head-relative flag positions onto the field's), the ball, the two goals and the number of
   players of each type, each scaled by its type's weight in the similarity. Scenes that are
   near in this space have near flags, ball, goals and player counts.
2. **Branch and bound** over the candidates: an upper bound of each one's similarity,
   vectorised (the named objects exactly, as fixed slots for ball, goals, flags and lines;
   for players and close objects the best their counts allow), then exact scores (the
   similarity's own rules, by assignment for players and close objects), best bound first,
   until no candidate left can beat the k-th best exact score.

:meth:`CaseIndex.brute_force` scores every case exactly (the reference); ``bench/search.py``
reports how often the two agree. The features are columns of the case-base store
(:mod:`sequences.store.index`), read as they lie in the mapped file; the candidates' objects
are gathered from its flat object table (:mod:`sequences.store.view`).
:meth:`CaseIndex.exact_nearest` gives what brute force gives, bounding every case first, at a
scale where scoring every case is too slow.
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from ..cases.case import Case, CaseBase
from ..cases.field import LANDMARKS
from ..cases.scene import Scene, SeenObject, object_type
from .similarity import CAP, TYPE_WEIGHTS, pair_costs
from .slots import (
    ALL_TYPES,
    FLAG_XY,
    RESIDUAL_TYPES,
    SLOT_INDEX,
    SLOT_TYPE,
    SLOT_TYPES,
    SLOTS,
    TYPE_WEIGHT,
)
from .view import index_view

__all__ = ["CaseIndex", "SceneArrays", "scene_arrays", "Match"]

_TYPE_MASKS = {t: (t == SLOT_TYPE) for t in SLOT_TYPES}
_TYPE_ONEHOT = np.stack([_TYPE_MASKS[t] for t in SLOT_TYPES], axis=1).astype(np.float32)


@attrs.frozen(eq=False)
class SceneArrays:
    """One scene as numbers: slot positions in the agent's frame (NaN: not seen), and the
    objects that have no slot (players, close objects), grouped by type."""

    xy: np.ndarray  # (S, 2) float64
    residual: dict  # type -> list[SeenObject]
    has_see: bool


def _pos(o: SeenObject) -> tuple[float, float]:
    d = CAP if o.dist is None else o.dist
    a = math.radians(o.dir)
    return d * math.cos(a), d * math.sin(a)


def scene_arrays(scene: Scene, own_team: str | None) -> SceneArrays:
    xy = np.full((len(SLOTS), 2), np.nan)
    residual: dict[str, list] = {}
    if scene.objects is None:
        return SceneArrays(xy, residual, False)
    for o in scene.objects:
        slot = None
        if not o.close and o.kind != "player":
            slot = SLOT_INDEX.get((o.kind, *o.marker))
        if slot is not None and np.isnan(xy[slot, 0]):
            xy[slot] = _pos(o)
        else:
            residual.setdefault(object_type(o, own_team), []).append(o)
    return SceneArrays(xy, residual, True)


def _pose(xy: np.ndarray) -> tuple[float, float, float, float, bool]:
    """(x, y, cos h, sin h, ok): the agent's pose from its named flags (Procrustes)."""
    rel = xy[1 : 1 + len(LANDMARKS)]
    mask = ~np.isnan(rel[:, 0]) & ~np.isnan(FLAG_XY[:, 0])
    if mask.sum() < 2:
        return 0.0, 0.0, 0.0, 0.0, False
    r = rel[mask]
    g = FLAG_XY[mask]
    rc = r - r.mean(axis=0)
    gc = g - g.mean(axis=0)
    # the rotation h that best maps r onto g: atan2(sum r x g, sum r . g)
    cross = float((rc[:, 0] * gc[:, 1] - rc[:, 1] * gc[:, 0]).sum())
    dot = float((rc * gc).sum())
    h = math.atan2(cross, dot)
    c, s = math.cos(h), math.sin(h)
    rot = r.mean(axis=0) @ np.array([[c, s], [-s, c]])
    x, y = g.mean(axis=0) - rot
    return float(x), float(y), c, s, True


def _features(sa: SceneArrays) -> np.ndarray:
    """The prefilter's point for one scene (Euclidean distances approximate dissimilarity)."""
    w = TYPE_WEIGHTS
    f = np.zeros(14)
    if not sa.has_see:
        f[13] = 10.0  # far from every scene with a see
        return f
    x, y, c, s, ok = _pose(sa.xy)
    if ok:
        f[0:4] = (x / CAP * w["flag"], y / CAP * w["flag"], c * w["flag"], s * w["flag"])
    else:
        f[4] = w["flag"]
    for k, (slot, wt) in enumerate(
        (
            (0, w["ball"]),
            (SLOT_INDEX[("goal", "l")], w["goal"]),
            (SLOT_INDEX[("goal", "r")], w["goal"]),
        )
    ):
        px, py = sa.xy[slot]
        if np.isnan(px):
            f[5 + 2 * k : 7 + 2 * k] = (1.5 * wt, -1.5 * wt)  # "not seen": a point of its own
        else:
            f[5 + 2 * k : 7 + 2 * k] = (px / CAP * wt, py / CAP * wt)
    for k, t in enumerate(RESIDUAL_TYPES):
        f[11 + k] = len(sa.residual.get(t, ())) / 4.0 * w[t]
    return f


@attrs.frozen
class Match:
    case: Case
    similarity: float
    position: int  # index in the case base's flat case order


class CaseIndex:
    """Search structure over one case base, built from its columns (:mod:`sequences.store.arrow`):
    for a stored case base the mapped index columns themselves, for one in memory the
    columns its cases make. The candidates' objects are gathered from the flat object table
    when a query needs them; no Python object a case is made to build it."""

    def __init__(self, case_base: CaseBase) -> None:
        self.case_base = case_base
        view = index_view(case_base)
        self.view = view
        self.cases = view.cases
        self.teams = view.teams
        self.has_see = view.has_see
        self.features = view.features
        self.res_counts = {t: view.counts[:, k] for k, t in enumerate(ALL_TYPES)}
        from scipy.spatial import cKDTree  # imported when first needed: a daemon never does

        # one point a group of alike cases (a copied episode's cases are one point, not forty)
        # (the sliding-midpoint tree, neither balanced nor compacted: built in a third of the
        # time, and its queries on these points were no slower)
        self.tree = cKDTree(self.features[view.rep], balanced_tree=False, compact_nodes=False) if len(view) else None

    def __len__(self) -> int:
        return len(self.view)

    # -- exact scoring, vectorised over candidates -----------------------------------------

    def _slot_part(self, q: SceneArrays, slots: tuple[np.ndarray, np.ndarray], fast: bool = False):
        """Per slot type, the (cost, units) of the named objects, vectorised (K,) over the
        candidates' slot positions ``slots`` (their positions with 0 for not seen, and the
        mask of the seen: :meth:`IndexView.slot_xy`); in float32 when ``fast`` (for the
        bounds), else float64 (the exact score). Distances only where the query saw the
        slot: where it did not, a candidate's object costs 1 and so does a missing one."""
        dtype = np.float32 if fast else np.float64
        cxy, cpres = slots
        qpres = ~np.isnan(q.xy[:, 0])
        cols, rest = np.flatnonzero(qpres), np.flatnonzero(~qpres)
        qxy = q.xy[cols].astype(dtype)
        sub = cxy[:, cols].astype(dtype, copy=False)  # (K, m, 2)
        pair = cpres[:, cols]
        dx = sub[:, :, 0] - qxy[None, :, 0]
        dy = sub[:, :, 1] - qxy[None, :, 1]
        d = np.sqrt(dx * dx + dy * dy)
        cost_q = np.where(pair, np.minimum(d, CAP) / CAP, 1.0).astype(dtype, copy=False)
        onehot = _TYPE_ONEHOT.astype(dtype)
        only_c = cpres[:, rest].astype(dtype) @ onehot[rest]  # (K, 4): seen by the candidate alone
        tc = cost_q @ onehot[cols] + only_c
        tu = onehot[cols].sum(axis=0)[None, :] + only_c
        return {
            t: (tc[:, k].astype(float), tu[:, k].astype(float)) for k, t in enumerate(SLOT_TYPES)
        }

    def _combine(self, idx, slot, extra_cost, extra_units, q: SceneArrays) -> np.ndarray:
        """The similarity from per-type costs and units (arrays over the candidates)."""
        if not q.has_see:
            return np.where(self.has_see[idx], 0.0, 1.0)
        n = len(idx)
        tc = np.zeros((n, len(ALL_TYPES)))
        tu = np.zeros((n, len(ALL_TYPES)))
        for k, t in enumerate(ALL_TYPES):
            c, u = slot.get(t, (0.0, 0.0))
            tc[:, k] = c + extra_cost[t]
            tu[:, k] = u + extra_units[t]
        present = tu > 0
        w = np.where(present, TYPE_WEIGHT, 0.0)
        num = (w * tc / np.where(present, tu, 1.0)).sum(axis=1)
        den = w.sum(axis=1)
        sim = np.where(den > 0, 1.0 - num / np.where(den > 0, den, 1.0), 1.0)
        return np.where(self.has_see[idx], np.clip(sim, 0.0, 1.0), 0.0)

    def _exact(self, q: SceneArrays, idx: np.ndarray) -> np.ndarray:
        """Exact similarity (as :func:`sequences.store.similarity.similarity`) of the query to the
        cases ``idx``."""
        idx = np.asarray(idx, dtype=np.int64)
        slot = self._slot_part(q, self.view.slot_xy(idx)) if q.has_see else {}
        types = (*SLOT_TYPES, *RESIDUAL_TYPES)
        extra_cost = {t: np.zeros(len(idx)) for t in types}
        extra_units = {t: np.zeros(len(idx)) for t in types}
        # close objects and players: by the similarity module's own rules, per candidate
        residuals = self.view.residuals(idx) if q.has_see else [{}] * len(idx)
        for k, res in enumerate(residuals):
            for t in set(res) | set(q.residual):
                a, b = q.residual.get(t, []), res.get(t, [])
                if a or b:
                    c_, u_ = pair_costs(a, b)
                    extra_cost[t][k] += c_
                    extra_units[t][k] += u_
        return self._combine(idx, slot, extra_cost, extra_units, q)

    def _upper_bound(self, q: SceneArrays, idx: np.ndarray) -> np.ndarray:
        """An upper bound of the exact similarity, vectorised: the named objects exactly, and
        for the rest the best their counts allow (every possible pair at cost 0, the extra
        objects alone)."""
        slot = self._slot_part(q, self.view.slot_xy(idx), fast=True) if q.has_see else {}
        extra_cost, extra_units = {}, {}
        for t in (*SLOT_TYPES, *RESIDUAL_TYPES):
            na = len(q.residual.get(t, ()))
            nb = self.res_counts[t][idx]
            extra_cost[t] = np.abs(nb - na).astype(float)
            extra_units[t] = np.maximum(nb, na).astype(float)
        return self._combine(idx, slot, extra_cost, extra_units, q) + 1e-5  # float32 slack

    # -- queries ---------------------------------------------------------------------------

    def query_arrays(self, scene: Scene, own_team: str | None) -> SceneArrays:
        return scene_arrays(scene, own_team)

    def nearest(
        self,
        scene: Scene,
        own_team: str | None = None,
        k: int = 1,
        candidates: int = 512,
        exclude: set[int] | None = None,
    ) -> list[Match]:
        """The ``k`` most similar cases (prefilter ``candidates``, then exact scores)."""
        if not len(self):
            return []
        q = scene_arrays(scene, own_team)
        groups = len(self.view.rep)
        m = min(groups, max(candidates, k) + (len(exclude) if exclude else 0))
        _d, g = self.tree.query(_features(q), k=m)
        g = np.atleast_1d(g).astype(np.int64)
        g = g[g < groups]  # (the tree pads with its size when asked for more than it has)
        return self._groups_nearest(q, g, k, exclude)

    def _groups_nearest(self, q: SceneArrays, g: np.ndarray, k: int, exclude, chunk: int | None = None) -> list[Match]:
        """The ``k`` best cases of the groups ``g``: a representative a group (its first
        case not excluded), branch and bound over those for the k best groups, then their
        cases in order (what scoring every case would give: alike cases score alike)."""
        view = self.view
        reps = view.rep[g]
        if exclude:
            ex = np.fromiter(exclude, dtype=np.int64)
            for j in np.flatnonzero(np.isin(reps, ex)):  # the group's next case stands for it
                left = view.group_members(int(g[j]))
                left = left[~np.isin(left, ex)]
                reps[j] = left[0] if len(left) else -1
            reps = reps[reps >= 0]
        out: list[tuple[float, int]] = []
        for sim, pos in self._branch_and_bound(q, reps, k, chunk):
            members = view.group_members(int(view.group_of[pos]))
            if exclude:
                members = members[~np.isin(members, ex)]
            out += [(sim, int(p)) for p in members[:k]]
        out.sort(key=lambda x: (-x[0], x[1]))
        return [Match(self.cases[p], s, p) for s, p in out[:k]]

    def _branch_and_bound(self, q: SceneArrays, idx: np.ndarray, k: int,
                          chunk: int | None = None) -> list[tuple[float, int]]:
        """(similarity, position) of the ``k`` best of the cases ``idx``, best first: by the
        upper bound, scored exactly until no unscored case can beat the k-th best exact
        score. ``chunk``: bound the cases that many at a time (over a whole case base)."""
        step = len(idx) if chunk is None else chunk
        ub = np.concatenate(
            [self._upper_bound(q, idx[s : s + step]) for s in range(0, len(idx), step)]
        ) if len(idx) else np.zeros(0)
        order = np.lexsort((idx, -ub))
        idx, ub = idx[order], ub[order]
        scored_idx: list[int] = []
        scored_sim: list[float] = []
        pos = 0
        # small batches first: most queries are settled by the first few, and one whose best
        # bound is 1 (a case alike, copied or recorded twice) by the first alone
        size = 1 if len(ub) and ub[0] >= 1.0 else 4
        while pos < len(idx):
            batch = idx[pos : pos + size]
            size = min(2 * size, 32)
            scored_idx += batch.tolist()
            scored_sim += self._exact(q, batch).tolist()
            pos += len(batch)
            if len(scored_sim) >= k:
                kth = sorted(scored_sim, reverse=True)[k - 1]
                if pos >= len(idx) or ub[pos] < kth:
                    break
        sims = np.array(scored_sim)
        ids = np.array(scored_idx, dtype=np.int64)
        best = np.lexsort((ids, -sims))[:k]  # best first; ties by case order
        return [(float(sims[j]), int(ids[j])) for j in best]

    def exact_nearest(
        self, scene: Scene, own_team: str | None = None, k: int = 1, exclude: set[int] | None = None
    ) -> list[Match]:
        """What :meth:`brute_force` gives, without scoring every case: every case's upper
        bound (vectorised, in chunks), then exact scores best bound first until no case left
        can beat the k-th best. The reference at a scale where scoring all is too slow."""
        q = scene_arrays(scene, own_team)
        g = np.arange(len(self.view.rep), dtype=np.int64)
        return self._groups_nearest(q, g, k, exclude, chunk=65536)

    def brute_force(
        self, scene: Scene, own_team: str | None = None, k: int = 1, exclude: set[int] | None = None
    ) -> list[Match]:
        """The reference: every case scored exactly."""
        q = scene_arrays(scene, own_team)
        idx = np.arange(len(self))
        if exclude:
            idx = np.array([i for i in idx if int(i) not in exclude], dtype=int)
        sims = (
            np.concatenate([self._exact(q, idx[s : s + 4096]) for s in range(0, len(idx), 4096)])
            if len(idx)
            else np.zeros(0)
        )
        order = np.lexsort((idx, -sims))[:k]
        return [Match(self.cases[int(idx[j])], float(sims[j]), int(idx[j])) for j in order]

    def best_similarity(self, scene: Scene, own_team: str | None = None) -> float:
        found = self.nearest(scene, own_team, k=1)
        return found[0].similarity if found else 0.0
