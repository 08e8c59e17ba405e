"""Imitation from a case base: the action of the most similar case, adapted to the scene at
hand; the stimuli the case base does not cover; how good a case base is, offline.

The learner of the paper plays from its case base (k-nearest neighbours over the similarity
of :mod:`sequences.store.similarity`). :class:`Imitator` is that learner's decision, with no wire:
the online agent (``expert_adapters.imitator``) and the offline evaluation call the same one.

**Retrieval.** The ``k`` most similar cases (:meth:`sequences.store.search.CaseIndex.nearest`);
with ``k > 1`` they vote for an action name, each with its similarity, and the most similar
case of the winning name is reused (ties: the name of the most similar case).

**Adaptation** (``adapt="direction"``, the default; ``"none"`` reuses the case's arguments
as they are). The usual CBR practice for RoboCup imitation is to reuse the action and adapt
the argument that points at something, keeping the rest:

* a ``turn`` (moment), a ``kick`` (power, direction) and a ``dash`` with a direction aim at
  something. Their reference object is the seen object of the case's scene whose direction
  relative to the body (see direction plus head angle) is nearest to the action's direction,
  within ``reference_tolerance`` degrees; the ball is taken first when it is within the
  tolerance. (A turn's direction is its moment: at rest the body turns by the moment.)
* If the same object (the same flag, goal or line, the ball, a player of the same team and
  number) is seen now, the direction keeps its offset from it: new = old + (where it is now -
  where it was in the case), normalised to [-180, 180] (and, for a turn, clipped to the
  moment range). Otherwise, or with no reference, the arguments are reused as they are.
* Powers, ``move``, ``catch``, ``tackle``, ``none`` are reused as they are.

**Runtime identification.** A decision is *uncovered* when its best similarity is below the
threshold T: the learner logs that stimulus as a problem of interest for the expert
(``expert_adapters.imitator``'s ``on_uncovered``, written by
:class:`sequences.active.mining.ProblemsWriter` in the format ``fakeserver mine`` writes).
"""

from __future__ import annotations

import math
from collections import Counter

import attrs
import numpy as np

from ..cases.case import Case, CaseBase
from ..cases.problem import Action
from ..cases.scene import Scene, SeenObject
from ..experiments.evaluation import Evaluation, evaluate
from ..store.search import CaseIndex, Match

__all__ = [
    "Decision",
    "Imitator",
    "adapt_action",
    "OfflineReport",
    "offline_evaluation",
    "split_by_time",
    "labelled_cases",
    "coverage_sweep",
    "COVERAGE_THRESHOLDS",
]

#: the sweep of thresholds the offline report gives coverage for
COVERAGE_THRESHOLDS = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))  # 0.5 .. 0.95


@attrs.frozen
class Decision:
    action: Action
    similarity: float  # the best case's
    nearest: str | None  # the best case, EPISODE:INDEX
    used: str | None  # the case whose action was reused
    covered: bool  # similarity >= the threshold
    reference: str | None = None  # the object the direction was adapted to


def _norm(angle: float) -> float:
    a = math.fmod(angle + 180.0, 360.0)
    if a < 0:
        a += 360.0
    return a - 180.0


def _body_dirs(scene: Scene) -> dict[tuple, SeenObject]:
    """The objects of a see with a full identity, by identity."""
    out = {}
    for o in scene.objects or ():
        if o.close or (o.kind == "player" and (o.team is None or o.unum is None)):
            continue
        out.setdefault(o.identity, o)
    return out


def _head(scene: Scene) -> float:
    return scene.body.head_angle or 0.0


def _reference(scene: Scene, direction: float, tolerance: float) -> SeenObject | None:
    """The object of ``scene`` nearest to ``direction`` (body-relative, deg) within
    ``tolerance``; the ball first when it is within it."""
    head = _head(scene)
    best, best_gap = None, tolerance
    for o in _body_dirs(scene).values():
        gap = abs(_norm(o.dir + head - direction))
        if o.kind == "ball" and gap <= tolerance:
            return o
        if gap <= best_gap:
            best, best_gap = o, gap
    return best


#: which argument of an action is a direction (index), for the actions that aim
_DIRECTION_ARG = {"turn": 0, "kick": 1}


def adapt_action(
    action: Action,
    case_scene: Scene,
    scene: Scene,
    tolerance: float = 15.0,
    moment: tuple[float, float] = (-180.0, 180.0),
) -> tuple[Action, str | None]:
    """``action`` (retrieved with ``case_scene``) adapted to ``scene`` by the rule of the module
    doc; returns the action and the name of its reference object (None: reused as it is)."""
    k = _DIRECTION_ARG.get(action.name)
    if action.name == "dash" and len(action.args) >= 2:
        k = 1
    if k is None or case_scene.objects is None or scene.objects is None:
        return action, None
    direction = action.args[k]
    ref = _reference(case_scene, direction, tolerance)
    if ref is None:
        return action, None
    now = _body_dirs(scene).get(ref.identity)
    if now is None:
        return action, None
    new = _norm(direction + (now.dir + _head(scene)) - (ref.dir + _head(case_scene)))
    if action.name == "turn":
        new = min(max(new, moment[0]), moment[1])
    args = list(action.args)
    args[k] = round(new, 2)
    return attrs.evolve(action, args=tuple(args)), ref.name


@attrs.define
class Imitator:
    """The case-based player's decision: the retrieved action, adapted (module doc)."""

    index: CaseIndex
    threshold: float = 0.8
    k: int = 1
    adapt: str = "direction"  # or "none"
    candidates: int = 512
    tolerance: float = 15.0

    def __attrs_post_init__(self) -> None:
        if self.adapt not in ("direction", "none"):
            raise ValueError(f"adapt is 'direction' or 'none', not {self.adapt!r}")
        if self.k < 1:
            raise ValueError("k must be at least 1")

    def decide(self, scene: Scene, team: str | None, exclude: set[int] | None = None) -> Decision:
        found = self.index.nearest(scene, team, k=self.k, candidates=self.candidates, exclude=exclude)
        return self.decide_from(scene, found)

    def decide_from(self, scene: Scene, found: list[Match]) -> Decision:
        if not found:
            return Decision(Action("none"), 0.0, None, None, False)
        best = found[0]
        chosen = best
        if len(found) > 1:
            votes: Counter = Counter()
            for m in found:
                votes[m.case.action.name] += m.similarity
            top = max(votes.values())
            # ties go to the name of the most similar case (found is best first)
            name = next(m.case.action.name for m in found if votes[m.case.action.name] == top)
            chosen = next(m for m in found if m.case.action.name == name)
        action, ref = chosen.case.action, None
        if self.adapt == "direction":
            action, ref = adapt_action(action, chosen.case.scene, scene, self.tolerance)
        action = attrs.evolve(action, others=())
        return Decision(
            action,
            best.similarity,
            best.case.key,
            chosen.case.key,
            best.similarity >= self.threshold,
            ref,
        )


# -- offline -------------------------------------------------------------------------------


@attrs.frozen
class OfflineReport:
    """How good a case base is on test cases: the imitator's actions scored against the
    recorded ones (:func:`sequences.experiments.evaluation.evaluate`), and coverage (the share of test
    stimuli with a case at least as similar as T) for a sweep of T."""

    evaluation: Evaluation
    threshold: float
    coverage: float  # at ``threshold``
    sweep: tuple[tuple[float, float], ...]  # (T, coverage)
    similarities: np.ndarray  # best similarity of each test case
    cases: int
    case_base: int
    seconds: float

    def as_json(self) -> dict:
        return {
            "cases": self.cases,
            "case_base": self.case_base,
            "threshold": self.threshold,
            "coverage": self.coverage,
            "sweep": [{"threshold": t, "coverage": c} for t, c in self.sweep],
            "similarity": {
                "median": float(np.median(self.similarities)) if self.cases else None,
                "p10": float(np.quantile(self.similarities, 0.1)) if self.cases else None,
            },
            "seconds": round(self.seconds, 2),
            **self.evaluation.as_json(),
        }


def coverage_sweep(similarities: np.ndarray, thresholds=COVERAGE_THRESHOLDS) -> tuple:
    n = max(1, len(similarities))
    return tuple((float(t), float(np.count_nonzero(similarities >= t)) / n) for t in thresholds)


def offline_evaluation(
    imitator: Imitator,
    test: list[tuple[Case, str | None]],
    thresholds=COVERAGE_THRESHOLDS,
    progress=None,
) -> OfflineReport:
    """Every test case (with its observer's team) put to the imitator; ``progress`` is called
    with the number done so far (every 100)."""
    import time

    started = time.perf_counter()
    pairs, sims = [], np.zeros(len(test))
    for i, (case, team) in enumerate(test):
        d = imitator.decide(case.scene, team)
        pairs.append((case.action.name, d.action.name))
        sims[i] = d.similarity
        if progress is not None and (i + 1) % 100 == 0:
            progress(i + 1)
    ev = evaluate(pairs)
    cov = float(np.count_nonzero(sims >= imitator.threshold)) / max(1, len(test))
    return OfflineReport(
        ev,
        imitator.threshold,
        cov,
        coverage_sweep(sims, thresholds),
        sims,
        len(test),
        len(imitator.index),
        time.perf_counter() - started,
    )


def split_by_time(cb: CaseBase, fraction: float) -> tuple[CaseBase, CaseBase]:
    """Each episode cut at ``fraction`` of its cases by time: the first part to learn from,
    the rest held out (a case base of the later cases) to test on."""
    if not 0.0 < fraction < 1.0:
        raise ValueError("the split is a fraction in (0, 1)")
    train, test = [], []
    for e in cb.episodes:
        cut = int(round(len(e.cases) * fraction))
        train.append(attrs.evolve(e, cases=e.cases[:cut]))
        held = tuple(attrs.evolve(c, index=i) for i, c in enumerate(e.cases[cut:]))
        test.append(attrs.evolve(e, cases=held))
    return CaseBase(tuple(train)), CaseBase(tuple(x for x in test if x.cases))


def labelled_cases(cb: CaseBase) -> list[tuple[Case, str | None]]:
    return [(c, e.team) for e in cb.episodes for c in e.cases]
