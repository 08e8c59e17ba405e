"""The active loop's domain parts (``fakeserver acquire`` runs the loop): which problems a
round puts to the expert, and the expert's answers as new cases with their provenance.

A round: identify problems of interest (runtime problems files written by ``fakeserver
imitate``, and mining a secondary case base: uncovered and rare) -> connect each to its
nearest case -> present them to the expert -> :func:`answers_as_episodes` -> the case base
grows -> coverage and offline F of a held-out test set, before and after.
"""

from __future__ import annotations

import attrs

from ..cases.case import Case, Episode
from ..cases.caselog import CaseRecord
from ..cases.problem import Problem
from .mining import ProblemOfInterest

__all__ = ["Target", "select_targets", "answers_as_episodes", "target_id"]


@attrs.frozen
class Target:
    """A problem put to the expert in a round, and why."""

    id: str
    problem: Problem
    reasons: tuple[str, ...]
    best_similarity: float
    team: str | None  # the observer's team in the problem's scene (for the similarity)
    source: str  # where it came from: a secondary case, a runtime problems file
    #: where it has no see: the problems it is decided on (its player's last see, in that
    #: see's cycle, and the see-less cycles since; ``sequences.connecting.build.see_lead``)
    lead: tuple[Problem, ...] = ()


def target_id(round_no: int, k: int) -> str:
    return f"r{round_no}-p{k}"


def select_targets(
    round_no: int,
    mined: list[tuple[ProblemOfInterest, Problem, str | None]] | list[tuple],
    runtime: list[tuple[str, Problem, dict]],
    limit: int | None,
    rare_share: float = 0.5,
    asked: set[str] | frozenset = frozenset(),
) -> list[Target]:
    """The round's problems: every rare one first (up to ``rare_share`` of ``limit``), then
    the least covered (lowest best similarity first), runtime and mined together; at most
    ``limit`` (None: all); none that an earlier round put already (``asked``: their sources,
    ``EPISODE:INDEX``; a rare action stays rare for a while, and its problems would come back
    every round). Deterministic: ties by where they came from. ``mined``: (problem of
    interest, problem, team) or (..., lead) with the problems its decision is made on;
    ``runtime``: (id, problem, record), a record's ``lead`` taken likewise."""
    pool = []
    for poi, problem, team, *lead in mined:
        pool.append(
            (poi.reasons, poi.best_similarity, f"{poi.episode}:{poi.index}", problem, team,
             tuple(lead[0]) if lead else ())
        )
    for pid, problem, rec in runtime:
        team = rec.get("team") if isinstance(rec, dict) else None
        pool.append(
            (
                tuple(rec.get("reasons", ("uncovered",))),
                float(rec.get("best_similarity", 0.0)),
                str(rec.get("episode", pid)) + f":{rec.get('index', pid)}",
                problem,
                team,
                tuple(rec.get("lead", ())) if isinstance(rec, dict) else (),
            )
        )
    pool = [p for p in pool if p[2] not in asked]
    rare = sorted((p for p in pool if "rare" in p[0]), key=lambda p: (p[1], p[2]))
    rest = sorted((p for p in pool if "rare" not in p[0]), key=lambda p: (p[1], p[2]))
    if limit is not None:
        rare = rare[: max(1, int(limit * rare_share))] if rare else []
        rest = rest[: max(0, limit - len(rare))]
    chosen = rare + rest
    return [
        Target(target_id(round_no, k), attrs.evolve(p[3], role="target"), p[0], p[1], p[4], p[2], p[5])
        for k, p in enumerate(chosen)
    ]


def answers_as_episodes(
    round_no: int,
    records: list[CaseRecord],
    targets: dict[str, Target],
    connecting: bool = False,
    expert: str = "expert",
) -> list[Episode]:
    """The expert's answers as cases: one episode per round and observer team, id
    ``active-r{round}[-TEAM]``, its source naming the expert and the round; each case is the
    problem's scene with the expert's answer (``connecting``: the answers to the connecting
    problems too). A case keeps the problem's time and play mode; its action is what the
    expert sent (the first body command of the cycle)."""
    by_team: dict[str | None, list[Case]] = {}
    for rec in records:
        if rec.role != "target" and not (connecting and rec.role == "connecting"):
            continue
        t = targets.get(rec.sequence.removeprefix("connect:"))
        team = t.team if t is not None else None
        p = rec.problem
        cases = by_team.setdefault(team, [])
        cases.append(
            Case(
                p.scene,
                rec.action,
                p.time,
                "",
                len(cases),
                p.play_mode,
                source=f"active: round {round_no}, {rec.sequence} step {rec.step} ({rec.role}), {expert}",
            )
        )
    episodes = []
    for team, cases in sorted(by_team.items(), key=lambda kv: str(kv[0])):
        eid = f"active-r{round_no}" + (f"-{team}" if team and len(by_team) > 1 else "")
        cases = [attrs.evolve(c, episode=eid, index=i) for i, c in enumerate(cases)]
        episodes.append(
            Episode(
                eid,
                tuple(cases),
                team,
                source=f"active: round {round_no}, answers of {expert} to {len(cases)} problems",
            )
        )
    return episodes
