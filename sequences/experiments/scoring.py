"""Scoring a campaign's answers: the scored problems of each trial out of its case logs, and
per (experiment, condition) the paper's measures per run (:mod:`sequences.experiments.evaluation`), their
mean over runs with a 95% confidence interval, the pooled per-action scores; the paper's
figures to set beside them."""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable

import attrs
import numpy as np

from ..cases.caselog import CaseLogContents
from ..cases.problem import SequenceHeader
from .evaluation import evaluate
from .shares import wilson

__all__ = [
    "PAPER_ACTIONS",
    "PAPER_TABLE1",
    "PAPER_MINING",
    "Answer",
    "trial_of",
    "answers_from_caselog",
    "answered_ids",
    "mean_interval",
    "score",
]

#: the actions the paper's global F is the mean over
PAPER_ACTIONS = ("dash", "turn", "kick")
#: the paper's Table 1 (global F, CMUnited as the expert)
PAPER_TABLE1 = {
    ("ordering", "original"): 0.82,
    ("ordering", "random"): 0.54,
    ("connecting", "with"): 0.80,
    ("connecting", "without"): 0.68,
}
#: Section 6.3: how many of 883 problems the expert answered with a kick
PAPER_MINING = {"mined": (634, 883), "random": (67, 883)}


def trial_of(header: SequenceHeader) -> tuple[str, str, int] | None:
    """(experiment, condition, run) of a trial's sequence header; None for other sequences."""
    extra = dict(header.extra)
    if "experiment" not in extra or "condition" not in extra:
        return None
    return str(extra["experiment"]), str(extra["condition"]), int(extra.get("run", 0))



@attrs.frozen
class Answer:
    """One scored problem of a trial: the known action and the one the expert answered."""

    trial: str
    experiment: str
    condition: str
    run: int
    step: int
    known: str
    answered: str
    #: the target's class where the design named it (``designs.target_class``)
    group: str | None = None


def answers_from_caselog(
    logs: Iterable[CaseLogContents], headers: dict[str, SequenceHeader]
) -> tuple[list[Answer], Counter]:
    """The scored answers (from case records or their outcomes, ``read_caselog(path,
    outcomes=True)``) of every trial presented whole (the last complete presentation
    where it was presented more than once, after an expert died), and how many
    presentations of each trial did not finish (``Counter`` by trial id)."""
    complete: dict[str, tuple[int, int]] = {}  # trial -> (log number, feed) of its last whole run
    unfinished: Counter = Counter()
    logs = list(logs)
    for n, log in enumerate(logs):
        for end in log.ends:
            if end.sequence not in headers:
                continue
            if end.complete:
                complete[end.sequence] = (n, end.feed)
            else:
                unfinished[end.sequence] += 1
    out = []
    for n, log in enumerate(logs):
        for c in log.cases:
            if complete.get(c.sequence) != (n, c.feed) or c.role != "target" or c.answer is None:
                continue
            header = headers[c.sequence]
            exp, cond, run = trial_of(header)
            group = _group(header)
            out.append(Answer(c.sequence, exp, cond, run, c.step, _name(c.answer), _name(c.action), group))
    return out, unfinished


def _group(header: SequenceHeader) -> str | None:
    for k, v in header.extra:
        if k == "target_class":
            return str(v)
    return None


def by_group(answers: list[Answer], experiment: str = "connecting") -> dict:
    """Per target class (:attr:`Answer.group`) and condition of one experiment: how many
    targets, and the share answered as known; with the control, each class's share of the
    gap (none removed - without, in answers) and how much of it ``with`` recovers."""
    counts: dict = defaultdict(lambda: defaultdict(lambda: [0, 0]))
    for a in answers:
        if a.experiment == experiment and a.group is not None:
            cell = counts[a.group][a.condition]
            cell[0] += 1
            cell[1] += a.known == a.answered
    out = {}
    for group, conds in sorted(counts.items()):
        row = {c: {"targets": n, "agreement": k / n, "known": k} for c, (n, k) in sorted(conds.items())}
        if {"with", "without", "whole"} <= set(row):
            gap = row["whole"]["known"] - row["without"]["known"]
            row["gap_answers"] = gap
            row["recovered"] = (row["with"]["known"] - row["without"]["known"]) / gap if gap else None
        out[group] = row
    total = sum(r.get("gap_answers", 0) for r in out.values() if (r.get("gap_answers") or 0) > 0)
    for r in out.values():
        if "gap_answers" in r:
            r["gap_share"] = r["gap_answers"] / total if total else None
    return out


def _name(action) -> str:
    """An action's name, from a case record (an Action) or an outcome (its name)."""
    return action if isinstance(action, str) else action.name


def answered_ids(logs: Iterable[CaseLogContents]) -> set[str]:
    """The sequences some log holds a complete presentation of."""
    return {e.sequence for log in logs for e in log.ends if e.complete}


def mean_interval(values: list[float], level: float = 0.95) -> dict:
    """Mean, standard deviation and the ``level`` confidence interval of the mean (Student's
    t over runs, clipped to [0, 1]: the values are F-measures); no interval from one run."""
    from scipy.special import (
        stdtrit,  # Student's t quantile (scipy.stats's t.ppf; a third of its import)
    )

    v = np.asarray(values, dtype=float)
    n = len(v)
    out = {"mean": float(v.mean()) if n else None, "runs": n, "sd": None, "low": None, "high": None}
    if n >= 2:
        sd = float(v.std(ddof=1))
        half = float(stdtrit(n - 1, 0.5 + level / 2)) * sd / math.sqrt(n)
        out.update(sd=sd, low=max(0.0, out["mean"] - half), high=min(1.0, out["mean"] + half))
    return out


def _paper(pairs) -> list[str]:
    known = {k for k, _a in pairs}
    return [a for a in PAPER_ACTIONS if a in known]


def score(answers: list[Answer], rare: str | None = None) -> dict:
    """Per (experiment, condition): every run's global F over the paper's actions (dash, turn
    and kick, those among the known answers) and over every known action (none and move
    included), their means with 95% intervals over runs, and the pooled per-action scores
    and confusion matrix of all runs. ``rare``: how many targets were answered with it."""
    groups: dict[tuple[str, str], dict[int, list[tuple[str, str]]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for a in answers:
        groups[(a.experiment, a.condition)][a.run].append((a.known, a.answered))
    out = {}
    for (exp, cond), runs in sorted(groups.items()):
        per_paper, per_all = [], []
        for run in sorted(runs):
            pairs = runs[run]
            per_paper.append(evaluate(pairs, _paper(pairs)).global_f)
            per_all.append(evaluate(pairs).global_f)
        pooled = [p for run in sorted(runs) for p in runs[run]]
        row = {
            "experiment": exp,
            "condition": cond,
            "scored": len(pooled),
            "runs": {
                str(r): {"paper_f": f, "all_f": g, "scored": len(runs[r])}
                for r, f, g in zip(sorted(runs), per_paper, per_all, strict=True)
            },
            "paper_f": mean_interval(per_paper),
            "all_f": mean_interval(per_all),
            "paper_actions": _paper(pooled),
            "pooled_paper": evaluate(pooled, _paper(pooled)).as_json(),
            "pooled_all": evaluate(pooled).as_json(),
            "paper": PAPER_TABLE1.get((exp, cond)),
            # the share of targets answered with the known action (global F is a mean over
            # actions: one rare action missed weighs as much as all the dashes)
            "agreement": sum(k == a for k, a in pooled) / len(pooled) if pooled else None,
        }
        if rare is not None:
            row["rare"] = {
                "action": rare,
                "answered": sum(a == rare for _k, a in pooled),
                "of": len(pooled),
            }
            row["rare"]["interval"] = wilson(row["rare"]["answered"], len(pooled))  # 95%
            if exp == "mining" and cond in PAPER_MINING:
                row["rare"]["paper"] = list(PAPER_MINING[cond])
        out[f"{exp}/{cond}"] = row
    return out
