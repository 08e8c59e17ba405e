"""Mining a secondary case base for problems of interest (the paper's section 4).

Given a primary case base (what the learner has) and a secondary one (more observations of
the same expert), a secondary case is a problem of interest when

* ``uncovered``: no primary case is more similar to it than the threshold T (the learner
  would have to answer it from a poor match), or
* ``rare``: its action is rare in the primary case base: its share of the primary's cases is
  below R (kick, in the Carleton trace, is about 1%).

Each problem of interest keeps its reason(s), the best primary similarity, the primary case
it was closest to, and where it came from (episode and time).
"""

from __future__ import annotations

import json
from pathlib import Path

import attrs

from ..cases.case import CaseBase
from ..cases.problem import Problem
from ..cases.seqfile import (
    SequenceFileError,
    Where,
    problem_from_json,
    problem_to_json,
    read_sequence_text,
)
from ..cases.storage import atomic_output
from ..cases.textfiles import read_file_text
from ..connecting.build import case_problems, see_lead
from ..store.search import CaseIndex

__all__ = ["ProblemOfInterest", "mine"]


@attrs.frozen
class ProblemOfInterest:
    episode: str
    index: int
    time: int
    reasons: tuple[str, ...]  # "uncovered", "rare"
    best_similarity: float
    nearest: str | None  # the nearest primary case, EPISODE:INDEX
    action: str
    action_share: float  # the action's share of the primary case base
    #: the observer's team in the problem's scene (which players are teammates)
    team: str | None = None


def mine(
    primary: CaseBase,
    secondary: CaseBase,
    threshold: float,
    rare_below: float,
    index: CaseIndex | None = None,
    candidates: int = 512,
) -> list[ProblemOfInterest]:
    index = index if index is not None else CaseIndex(primary)
    counts = primary.action_counts()
    total = max(1, sum(counts.values()))
    out = []
    for episode in secondary.episodes:
        for case in episode.cases:
            found = index.nearest(case.scene, episode.team, k=1, candidates=candidates)
            best = found[0].similarity if found else 0.0
            share = counts.get(case.action.name, 0) / total
            reasons = []
            if best < threshold:
                reasons.append("uncovered")
            if share < rare_below:
                reasons.append("rare")
            if reasons:
                out.append(
                    ProblemOfInterest(
                        episode.id,
                        case.index,
                        case.time,
                        tuple(reasons),
                        best,
                        found[0].case.key if found else None,
                        case.action.name,
                        share,
                        episode.team,
                    )
                )
    return out


PROBLEMS_FORMAT = "rcss-fakeserver/problems"


class ProblemsWriter:
    """A problems file written as the problems come: the header first, then one line each,
    flushed at once (a killed writer loses at most the line it was writing). ``count`` in the
    header is None when the number is not known beforehand (runtime identification)."""

    def __init__(self, path, meta: dict, count: int | None = None, fh=None) -> None:
        # ``fh``: write into an open file (an atomic output) instead of ``path``
        self._own = fh is None
        self._fh = Path(path).open("w", encoding="utf-8") if fh is None else fh  # noqa: SIM115 (closed by close())
        self.written = 0
        head = {"kind": "problems", "format": PROBLEMS_FORMAT, "format_version": 1, "count": count, **meta}
        self._fh.write(json.dumps(head) + "\n")
        self._fh.flush()

    def write(self, p: ProblemOfInterest, problem: Problem, lead=()) -> None:
        """One problem of interest; ``lead``: where it has no see, the problems it is decided
        on (:func:`sequences.connecting.build.see_lead`), for ``fakeserver connect
        --last-see``."""
        rec = {
            "kind": "problem_of_interest",
            "id": f"poi-{self.written}",
            **attrs.asdict(p),
            "problem": problem_to_json(attrs.evolve(problem, role="target"), 0),
        }
        rec["reasons"] = list(p.reasons)
        if lead:
            rec["lead"] = [
                problem_to_json(attrs.evolve(q, role="connecting"), k) for k, q in enumerate(lead)
            ]
        self._fh.write(json.dumps(rec, separators=(",", ":")) + "\n")
        self._fh.flush()
        self.written += 1

    def close(self) -> None:
        if self._own:
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_problems(
    path, problems: list[ProblemOfInterest], secondary: CaseBase, meta: dict
) -> None:
    """The problems of interest as JSON lines: a header, then one line each with its reasons,
    score, source, and the problem itself (as in a sequence file) for ``fakeserver connect``;
    a problem without a see with its lead (the see its player last had, in that see's cycle,
    and the see-less cycles since)."""
    episodes = {e.id: e for e in secondary.episodes}
    with atomic_output(path) as fh, ProblemsWriter(path, meta, len(problems), fh) as out:
        for p in problems:
            cases = episodes[p.episode].cases
            case = cases[p.index]
            lead = case_problems(see_lead(cases, p.index), "connecting")
            out.write(p, Problem(case.scene, case.time, case.play_mode, "target"), lead)


def read_problems(path) -> list[tuple[str, Problem, dict]]:
    """(id, problem, record) of each problem of interest in a problems file (or of each
    problem of a sequence file: any problem can be a problem of interest). The record's
    ``lead``, where it has one, is read as a tuple of problems."""
    text = read_file_text(path)
    first = text.split("\n", 1)[0]
    try:
        head = json.loads(first)
    except json.JSONDecodeError as exc:
        raise SequenceFileError(str(path), 1, "header", f"not JSON: {exc.msg}") from None
    if isinstance(head, dict) and head.get("kind") == "sequence":
        out = []
        for seq in read_sequence_text(text, str(path)):
            for i, p in enumerate(seq.problems):
                out.append((f"{seq.id}:{i}", p, {}))
        return out
    if not isinstance(head, dict) or head.get("format") != PROBLEMS_FORMAT:
        raise SequenceFileError(
            str(path), 1, "header", f"not a problems file ({PROBLEMS_FORMAT}) nor a sequence file"
        )
    out = []
    for lineno, raw in enumerate(text.splitlines()[1:], 2):
        if not raw.strip():
            continue
        where = Where(str(path), lineno)
        try:
            rec = json.loads(raw)
        except json.JSONDecodeError as exc:
            where.fail("line", f"not JSON: {exc.msg}")
        if not isinstance(rec, dict) or "problem" not in rec:
            where.fail("problem", "missing")
        problem = problem_from_json(rec["problem"], where, 0)
        lead = rec.get("lead")
        if lead is not None:
            if not isinstance(lead, list):
                where.fail("lead", "not a list of problems")
            rec["lead"] = tuple(problem_from_json(q, where, k, f"lead[{k}]") for k, q in enumerate(lead))
        out.append((str(rec.get("id", f"poi-{lineno}")), problem, rec))
    return out
