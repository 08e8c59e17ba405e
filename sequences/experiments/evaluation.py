"""Measuring answers against known solutions: the paper's equations 1 to 4.

For each action a (``dash``, ``turn``, ``kick``, ..., and ``none`` for no body command):

* precision P_a = (cases answered a that should be a) / (cases answered a)      (eq. 1)
* recall    R_a = (cases answered a that should be a) / (cases that should be a) (eq. 2)
* F_a = 2 P_a R_a / (P_a + R_a)                                                   (eq. 3)
* global F = the mean of F_a over the actions                                     (eq. 4)

The actions averaged over are those that occur among the known answers (``actions`` can name
them instead). An action that is never answered has no precision: it counts as P = 0, so its
F is 0, and it pulls the global F down as it should (an agent that never kicks has not learnt
to kick). An action answered but never known is not averaged (it has no recall), but its
false answers lower the precision of nothing else and show in the confusion matrix.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable

import attrs

__all__ = ["ActionScore", "Evaluation", "evaluate", "format_table"]


@attrs.frozen
class ActionScore:
    action: str
    precision: float
    recall: float
    f: float
    known: int  # how many cases should be this action
    answered: int  # how many cases were answered this action
    correct: int


@attrs.frozen
class Evaluation:
    scores: tuple[ActionScore, ...]
    global_f: float
    confusion: dict  # known -> answered -> count
    cases: int

    def as_json(self) -> dict:
        return {
            "cases": self.cases,
            "global_f": self.global_f,
            "actions": {s.action: attrs.asdict(s) for s in self.scores},
            "confusion": self.confusion,
        }


def evaluate(pairs: Iterable[tuple[str, str]], actions: Iterable[str] | None = None) -> Evaluation:
    """``pairs`` of (known action, answered action)."""
    pairs = list(pairs)
    confusion: dict[str, Counter] = {}
    known = Counter()
    answered = Counter()
    correct = Counter()
    for k, a in pairs:
        confusion.setdefault(k, Counter())[a] += 1
        known[k] += 1
        answered[a] += 1
        if k == a:
            correct[k] += 1
    names = sorted(known) if actions is None else list(actions)
    scores = []
    for name in names:
        p = correct[name] / answered[name] if answered[name] else 0.0
        r = correct[name] / known[name] if known[name] else 0.0
        f = 2 * p * r / (p + r) if p + r > 0 else 0.0
        scores.append(ActionScore(name, p, r, f, known[name], answered[name], correct[name]))
    global_f = sum(s.f for s in scores) / len(scores) if scores else 0.0
    matrix = {k: dict(sorted(v.items())) for k, v in sorted(confusion.items())}
    return Evaluation(tuple(scores), global_f, matrix, len(pairs))


def format_table(ev: Evaluation) -> str:
    """A table for people: per action P, R, F, counts; the global F; the confusion matrix."""
    lines = [
        f"{'action':10s} {'precision':>9s} {'recall':>7s} {'F':>6s} {'known':>6s} {'answered':>8s}"
    ]
    for s in ev.scores:
        lines.append(
            f"{s.action:10s} {s.precision:9.3f} {s.recall:7.3f} {s.f:6.3f} {s.known:6d} {s.answered:8d}"
        )
    lines.append(f"global F = {ev.global_f:.3f} over {len(ev.scores)} actions, {ev.cases} cases")
    cols = sorted({a for row in ev.confusion.values() for a in row} | set(ev.confusion))
    lines.append("")
    lines.append("confusion (rows: known, columns: answered)")
    lines.append(" " * 10 + "".join(f"{c:>8s}" for c in cols))
    for k in sorted(ev.confusion):
        lines.append(f"{k:10s}" + "".join(f"{ev.confusion[k].get(c, 0):8d}" for c in cols))
    return "\n".join(lines)
