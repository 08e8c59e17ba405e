"""Hidden state: pairs of near-identical problems an expert answered differently (its
answer depended on something the scene does not show), in a case base or in what experts
answered in campaigns."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable

import attrs
import numpy as np

from ..cases.case import Case, CaseBase, Episode
from ..cases.caselog import CaseLogContents
from ..store.search import CaseIndex

__all__ = ["HiddenPair", "answers_case_base", "hidden_state"]


@attrs.frozen
class HiddenPair:
    """Two near-identical problems answered differently: the expert's answer depended on
    something the scene does not show (its memory, its own timer, a message)."""

    similarity: float
    a: Case
    b: Case


def hidden_state(
    cb: CaseBase,
    bound: float = 0.95,
    limit: int = 50,
    sample: int | None = None,
    seed: int = 0,
    index: CaseIndex | None = None,
    k: int = 8,
) -> list[HiddenPair]:
    """Pairs of cases of ``cb`` more similar than ``bound`` whose actions differ (by name),
    most similar first, at most ``limit``; each case queried against the others (its ``k``
    nearest), ``sample`` of them at random when given. A pair is listed once."""
    index = index if index is not None else CaseIndex(cb)
    n = len(index)
    queries = np.arange(n)
    if sample is not None and sample < n:
        queries = np.sort(np.random.default_rng(seed).choice(n, size=sample, replace=False))
    found: dict[tuple[int, int], float] = {}
    for q in queries.tolist():
        case, team = index.cases[q], index.teams[q]
        if case.scene.objects is None:
            continue
        for m in index.nearest(case.scene, team, k=k + 1, exclude={q}):
            if m.similarity < bound:
                break
            if m.case.action.name != case.action.name:
                found[(min(q, m.position), max(q, m.position))] = m.similarity
    ranked = sorted(found.items(), key=lambda kv: (-kv[1], kv[0]))[:limit]
    return [HiddenPair(s, index.cases[i], index.cases[j]) for (i, j), s in ranked]


def answers_case_base(logs: Iterable[CaseLogContents]) -> CaseBase:
    """What experts answered in campaigns as a case base: one episode per client (team and
    unum), its cases in the order they were presented, each the problem's scene with the
    expert's action (so :func:`hidden_state` can look for its hidden state too)."""
    by_client: dict[tuple, list] = defaultdict(list)
    for log in logs:
        for rec in log.cases:
            by_client[(rec.client.team, rec.client.unum)].append(rec)
    episodes = []
    for (team, unum), recs in sorted(by_client.items(), key=lambda kv: (str(kv[0][0]), kv[0][1])):
        eid = f"answers-{team}-{unum}"
        cases = tuple(
            Case(
                r.problem.scene,
                r.action,
                r.problem.time,
                eid,
                i,
                r.problem.play_mode,
                source=r.sequence,
            )
            for i, r in enumerate(recs)
        )
        episodes.append(Episode(eid, cases, team=team, side=recs[0].client.side, unum=unum))
    return CaseBase(tuple(episodes))
