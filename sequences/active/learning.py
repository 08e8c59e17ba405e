"""The learner's curve (``fakeserver experiment learning``): a first case base grown to the
same sizes by watching longer and by asking, and the learner measured after each size on a
held-out test set.

The arms, each run once per seed:

* ``passive``: more observed cases, drawn from a pool of recorded cases (at random by the
  seed, or in order), their recorded actions kept;
* ``active``: the product's loop, the pool mined against the case base as it is now: the
  rare problems first (an action whose share of the case base is below ``rare_below``, up to
  ``rare_share`` of a step), then the least covered (lowest best similarity first) or, to
  select by uncertainty, those whose nearest cases agree least on the action; their answers
  come from the expert;
* ``random``: the passive arm's draws put to the expert (the paper's random baseline): it
  differs from ``passive`` in who answers, from ``active`` in which problems are asked;
* ``active-recorded``: the active arm's problems with their recorded actions: the active
  arm as it would be had the expert answered through the product as it did in the game.

Every arm chooses from the same *eligible* part of the pool (the seed's draw of
``pool_share`` of it), and nothing is chosen twice.

**The learner's search, grown.** The similarity of two scenes does not depend on the case
base they are in, so the nearest cases of a grown case base are the nearest of the first
(searched once, :class:`Nearest`) merged with those of the cases each step adds
(:meth:`Nearest.grown`). The first case base's candidates are what its own search keeps; the
union's search would keep a subset of the two searches' candidates, so the merge finds the
same cases or more similar ones. Ties keep the order the grown case base would give: the
first case base's cases, then the added ones.
"""

from __future__ import annotations

from collections import Counter

import attrs
import numpy as np

from ..cases.case import Case
from ..experiments.evaluation import evaluate
from ..experiments.scoring import PAPER_ACTIONS, mean_interval
from ..store.search import CaseIndex, Match
from .imitation import COVERAGE_THRESHOLDS, Imitator, coverage_sweep

__all__ = [
    "ARMS",
    "Learner",
    "Nearest",
    "measure",
    "paper_f",
    "eligible_positions",
    "draw_order",
    "rank_for_asking",
    "vote_margins",
    "steps_of",
    "curves",
    "summary",
]

ARMS = ("passive", "active", "random", "active-recorded")


@attrs.frozen
class Learner:
    """An imitator's settings, named in the report: ``k`` nearest cases voting with their
    similarity (k 1: the most similar case's action), adapted or not."""

    name: str
    k: int = 1
    threshold: float = 0.85
    adapt: str = "direction"

    def as_json(self) -> dict:
        return {"name": self.name, "k": self.k, "threshold": self.threshold, "adapt": self.adapt,
                "vote": "by similarity" if self.k > 1 else "the most similar case"}


@attrs.frozen
class Nearest:
    """For each query (a scene and its observer's team), the ``k`` nearest cases of a case
    base: their flat positions (-1: fewer than k) and similarities, best first; ``cases``
    are that case base's cases in flat order."""

    positions: np.ndarray  # (n, k) int64
    similarities: np.ndarray  # (n, k) float64, -inf where there is none
    cases: tuple[Case, ...]

    @classmethod
    def search(cls, index: CaseIndex, queries: list[tuple[Case, str | None]], k: int) -> Nearest:
        n = len(queries)
        pos = np.full((n, k), -1, dtype=np.int64)
        sim = np.full((n, k), -np.inf)
        if len(index):
            for i, (case, team) in enumerate(queries):
                for j, m in enumerate(index.nearest(case.scene, team, k=k)):
                    pos[i, j], sim[i, j] = m.position, m.similarity
        return cls(pos, sim, tuple(index.cases))

    def grown(self, added: CaseIndex, queries: list[tuple[Case, str | None]]) -> Nearest:
        """The nearest cases once the cases of ``added`` follow this case base's (positions
        after its own): this search merged with that of the added cases alone."""
        k = self.positions.shape[1]
        more = Nearest.search(added, queries, k)
        shift = np.where(more.positions >= 0, more.positions + len(self.cases), -1)
        pos = np.concatenate([self.positions, shift], axis=1)
        sim = np.concatenate([self.similarities, more.similarities], axis=1)
        # best first, ties by position (where none: last)
        order = np.lexsort((np.where(pos >= 0, pos, np.iinfo(np.int64).max), -sim), axis=1)[:, :k]
        rows = np.arange(len(pos))[:, None]
        return Nearest(pos[rows, order], sim[rows, order], self.cases + tuple(added.cases))

    def best(self) -> np.ndarray:
        """Each query's best similarity (0 where the case base is empty)."""
        return np.where(self.positions[:, 0] >= 0, self.similarities[:, 0], 0.0)

    def matches(self, i: int, k: int) -> list[Match]:
        row = self.positions[i, :k]
        return [Match(self.cases[p], float(s), int(p)) for p, s in zip(row, self.similarities[i, :k], strict=True) if p >= 0]


def measure(learner: Learner, test: list[tuple[Case, str | None]], nearest: Nearest) -> dict:
    """The learner on the test cases (``nearest``: their nearest cases in the case base
    learnt from): its global F and F per action (every action the test holds), coverage at
    its threshold and for the sweep of thresholds."""
    # the decision from cases found already: the imitator's search is not used
    imitator = Imitator(None, learner.threshold, learner.k, learner.adapt)  # type: ignore[arg-type]
    pairs, sims = [], np.zeros(len(test))
    for i, (case, _team) in enumerate(test):
        d = imitator.decide_from(case.scene, nearest.matches(i, learner.k))
        pairs.append((case.action.name, d.action.name))
        sims[i] = d.similarity
    ev = evaluate(pairs)
    return {
        "global_f": ev.global_f,
        "f": {s.action: s.f for s in ev.scores},
        "coverage": float(np.count_nonzero(sims >= learner.threshold)) / max(1, len(test)),
        "sweep": [list(x) for x in coverage_sweep(sims, COVERAGE_THRESHOLDS)],
    }


# -- choosing what a step adds ---------------------------------------------------------------


def eligible_positions(n: int, share: float, seed: int) -> np.ndarray:
    """The pool's cases a seed may draw from: ``share`` of its ``n`` cases drawn by the seed
    (all of them at 1), in pool order."""
    if not 0.0 < share <= 1.0:
        raise ValueError("the pool share is in (0, 1]")
    if share >= 1.0:
        return np.arange(n, dtype=np.int64)
    rng = np.random.default_rng([seed, 1])
    return np.sort(rng.choice(n, size=int(round(share * n)), replace=False)).astype(np.int64)


def draw_order(eligible: np.ndarray, seed: int, order: str) -> np.ndarray:
    """The order the passive and random arms take the eligible cases in: a permutation by
    the seed, or the pool's order."""
    if order == "in-order":
        return eligible.copy()
    if order != "random":
        raise ValueError(f"the draw is 'random' or 'in-order', not {order!r}")
    return np.random.default_rng([seed, 2]).permutation(eligible)


def rank_for_asking(
    best: np.ndarray,
    actions: list[str],
    counts: Counter,
    candidates: np.ndarray,
    count: int,
    threshold: float,
    rare_below: float,
    rare_share: float = 0.5,
    margin: np.ndarray | None = None,
) -> list[tuple[int, tuple[str, ...]]]:
    """What the active arm asks next: ``count`` of the pool positions ``candidates`` (none
    asked before), each with its reasons. An action is rare while its share of the case base
    as it is now (``counts``) is below ``rare_below``; the rare problems come first, up to
    ``rare_share`` of ``count``, least covered first; then the rest by their best similarity
    (``best``, against the case base as it is now), lowest first: ``uncovered`` below T,
    ``least covered`` at or above it. With ``margin`` (:func:`vote_margins`) the rest are
    taken by it instead, least sure first (``uncertain`` where the nearest cases do not all
    agree), then by similarity. Ties by pool position."""
    total = max(1, sum(counts.values()))
    cand = np.asarray(candidates, dtype=np.int64)
    # (a problem of unknown action, "", is never rare)
    rare_names = {a for a in set(actions[p] for p in cand.tolist()) if a and counts.get(a, 0) / total < rare_below}
    is_rare = np.fromiter((actions[p] in rare_names for p in cand.tolist()), dtype=bool, count=len(cand))
    order = np.lexsort((cand, best[cand]))  # by similarity, then position
    ranked = cand[order]
    rare_first = ranked[is_rare[order]]
    if count <= 0:
        return []
    rare_pick = rare_first[: max(1, int(count * rare_share))] if len(rare_first) else rare_first
    taken = set(rare_pick.tolist())
    if margin is not None:
        ranked = cand[np.lexsort((cand, best[cand], margin[cand]))]
    rest = [p for p in ranked.tolist() if p not in taken][: count - len(rare_pick)]

    def why(p: int) -> tuple[str, ...]:
        out = ("uncovered",) if best[p] < threshold else ()
        if margin is not None and margin[p] < 1.0:
            out += ("uncertain",)
        return out

    picks = [(p, ("rare", *why(p))) for p in rare_pick.tolist()]
    return picks + [(p, why(p) or ("least covered",)) for p in rest]


def vote_margins(nearest: Nearest, k: int) -> np.ndarray:
    """How sure the ``k`` nearest cases of each query are of its action: the share of their
    similarity voting for the first action less the second's (1: all agree; 0 for a query
    with none)."""
    out = np.zeros(len(nearest.positions))
    for i in range(len(out)):
        votes: Counter = Counter()
        for m in nearest.matches(i, k):
            votes[m.case.action.name] += max(m.similarity, 1e-9)
        if not votes:
            continue
        top = sorted(votes.values(), reverse=True) + [0.0]
        out[i] = (top[0] - top[1]) / sum(votes.values())
    return out


def steps_of(sizes) -> list[tuple[int, int]]:
    """(size, cases this step adds) for growing to ``sizes`` in turn (increasing, positive)."""
    sizes = [int(s) for s in sizes]
    if not sizes or any(s <= 0 for s in sizes) or any(b <= a for a, b in zip(sizes, sizes[1:], strict=False)):
        raise ValueError("the sizes are positive and increasing")
    return [(s, s - prev) for prev, s in zip([0, *sizes], sizes, strict=False)]


# -- the curves -------------------------------------------------------------------------------


def curves(rows: list[dict], baseline: dict) -> dict:
    """Per learner, per arm, per size: the mean and 95% interval over seeds of global F, of
    F per action and of coverage, and the cases the arm actually added. ``rows``: one per
    (arm, seed, size) with ``learners`` (name -> measure) and ``added`` (cases so far);
    ``baseline``: the first case base's measure per learner (size 0, every arm's start)."""
    out: dict = {}
    learners = sorted({name for r in rows for name in r["learners"]} | set(baseline))
    arms = [a for a in ARMS if any(r["arm"] == a for r in rows)]
    for name in learners:
        per_arm = {}
        for arm in arms:
            points = []
            if name in baseline:
                b = baseline[name]
                points.append({"size": 0, "added": {"mean": 0.0}, "seeds": 1, "global_f": mean_interval([b["global_f"]]),
                               "paper_f": mean_interval([paper_f(b)]), "coverage": mean_interval([b["coverage"]]),
                               "f": {a: mean_interval([v]) for a, v in sorted(b["f"].items())}})  # fmt: skip
            for size in sorted({r["size"] for r in rows if r["arm"] == arm}):
                at = sorted((r for r in rows if r["arm"] == arm and r["size"] == size and name in r["learners"]),
                            key=lambda r: r["seed"])  # fmt: skip
                if not at:
                    continue
                ms = [r["learners"][name] for r in at]
                actions = sorted({a for m in ms for a in m["f"]})
                points.append({
                    "size": size,
                    "added": {"mean": float(np.mean([r["added"] for r in at])), "min": min(r["added"] for r in at)},
                    "seeds": len(at),
                    "global_f": mean_interval([m["global_f"] for m in ms]),
                    "paper_f": mean_interval([paper_f(m) for m in ms]),
                    "coverage": mean_interval([m["coverage"] for m in ms]),
                    "f": {a: mean_interval([m["f"].get(a, 0.0) for m in ms]) for a in actions},
                })  # fmt: skip
            per_arm[arm] = points
        out[name] = per_arm
    return out


def paper_f(m: dict) -> float:
    """Global F over the paper's actions (dash, turn, kick) among those a measure's test
    holds: the mean of their F, so that an action the test holds a handful of (move) or
    the learner cannot answer (none) does not move the figure by itself."""
    fs = [m["f"][a] for a in PAPER_ACTIONS if a in m["f"]]
    return sum(fs) / len(fs) if fs else 0.0


def _apart(a: dict, b: dict) -> bool | None:
    if a.get("low") is None or b.get("low") is None:
        return None
    return bool(a["low"] > b["high"] or b["low"] > a["high"])


def summary(curve: dict, figure: str = "global_f") -> dict:
    """For one learner's curves: at the largest size both arms reached, global F active minus
    passive (and random minus passive, active minus random where there is a random arm), and
    whether their 95% intervals over seeds are apart (None: fewer than two seeds); ``figure``
    ``paper_f`` for the figures over the paper's actions. With global F, ``paper_actions``
    holds the same over the paper's actions."""
    out: dict = {}
    pairs = [("active", "passive"), ("random", "passive"), ("active", "random"),
             ("active-recorded", "passive"), ("active", "active-recorded")]  # fmt: skip
    for a, b in pairs:
        if a not in curve or b not in curve:
            continue
        sa = {p["size"]: p for p in curve[a] if p["size"]}
        sb = {p["size"]: p for p in curve[b] if p["size"]}
        both = sorted(set(sa) & set(sb))
        if not both:
            continue
        size = both[-1]
        fa, fb = sa[size][figure], sb[size][figure]
        key = f"{a}_minus_{b}".replace("-", "_")
        out.setdefault("size", size)
        out[key] = fa["mean"] - fb["mean"]
        out[f"{key}_apart"] = _apart(fa, fb)
        per_action = {}
        for act in sorted(set(sa[size]["f"]) | set(sb[size]["f"])):
            per_action[act] = (sa[size]["f"].get(act, {}).get("mean") or 0.0) - (sb[size]["f"].get(act, {}).get("mean") or 0.0)
        out[f"{key}_by_action"] = per_action
    if "active_minus_passive" in out:
        out["intervals_apart"] = out["active_minus_passive_apart"]
    if figure == "global_f" and out:
        out["paper_actions"] = {k: v for k, v in summary(curve, "paper_f").items() if not k.endswith("_by_action")}
    return out
