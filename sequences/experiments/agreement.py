"""The same problem answered alike in two presentations: the ordering experiment's original
order against its random order, problem by problem.

Global F in each order says how well the expert matches the recording; this says how much
its answer to a problem depends on what was shown before it. A purely reactive agent (a
function of the current see, as Krislet is meant to be) answers every problem alike in both
orders, whatever the recording says; where it does not, the presentation or the agent's own
timing decides, not the order. Each ordering trial's header names the case each step shows
(``extra["cases"]``, :func:`sequences.experiments.designs.ordering_trials`).
"""

from __future__ import annotations

from collections import Counter, defaultdict

__all__ = ["order_agreement"]


def order_agreement(answers, headers: dict) -> dict | None:
    """Of the problems scored in both orders of one run of one episode, how many were
    answered alike: in all (``alike`` of ``of``, ``share``), per run, and the answer pairs
    (original, random) that differed, most common first. None without ordering trials
    that name their cases (a campaign designed before they did)."""
    shown: dict[tuple[str, str], dict[int, str]] = defaultdict(dict)
    for a in answers:
        if a.experiment != "ordering":
            continue
        cases = dict(headers[a.trial].extra).get("cases") if a.trial in headers else None
        if cases is None or not 0 <= a.step < len(cases):
            continue
        unit = a.trial.rsplit("/", 1)[0]  # ordering/rNN/EPISODE
        shown[(unit, a.condition)][int(cases[a.step])] = a.answered
    runs: dict[str, Counter] = defaultdict(Counter)
    differ: Counter = Counter()
    for (unit, cond), original in shown.items():
        if cond != "original" or (unit, "random") not in shown:
            continue
        randomly = shown[(unit, "random")]
        run = unit.split("/")[1].lstrip("r").lstrip("0") or "0"
        for index in sorted(original.keys() & randomly.keys()):
            pair = (original[index], randomly[index])
            runs[run]["of"] += 1
            runs[run]["alike"] += pair[0] == pair[1]
            if pair[0] != pair[1]:
                differ[pair] += 1
    if not runs:
        return None
    alike = sum(c["alike"] for c in runs.values())
    of = sum(c["of"] for c in runs.values())
    return {
        "alike": alike,
        "of": of,
        "share": alike / of if of else None,
        "runs": {r: {"alike": c["alike"], "of": c["of"]} for r, c in sorted(runs.items(), key=lambda kv: int(kv[0]))},
        "differ": [
            {"original": o, "random": r, "count": n} for (o, r), n in differ.most_common()
        ],
    }
