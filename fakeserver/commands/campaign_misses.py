"""Pictures of a campaign's misses: what the expert was shown where it answered otherwise
than known (``fakeserver plot``), for the report."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["miss_pictures"]


def _sequences_by_id(path: Path, ids: set[str]) -> list:
    """The sequences of ``path`` with these ids, reading only their lines."""
    from sequences.cases.seqfile import read_sequence_text
    from sequences.cases.textfiles import is_header_line, iter_file_lines

    keep, take = [], False
    for _lineno, line in iter_file_lines(path):
        if is_header_line(line):
            take = json.loads(line).get("id") in ids
        if take:
            keep.append(line)
    return read_sequence_text("".join(keep), str(path)) if keep else []


#: the misses a report names
LISTED = 6


def miss_pictures(folder: Path, answers: list, pictures: int = 0) -> list[dict]:
    """The first :data:`LISTED` trials (or ``pictures``, if more) whose target was answered
    otherwise than known, and for the first ``pictures`` of them a picture (``fakeserver
    plot``, in ``plots/misses/``) of what the expert was shown (none without matplotlib).
    Pictures are asked for (``--miss-plots N``): a campaign's report is written without
    drawing them (seconds of matplotlib a picture), and ``experiment report --miss-plots
    N`` draws them later."""
    from .plots import available

    limit = max(LISTED, pictures)
    wrong = [a for a in answers if a.known != a.answered]
    chosen, seen = [], set()
    for a in wrong:
        if a.trial not in seen:
            seen.add(a.trial)
            chosen.append(a)
        if len(chosen) >= limit:
            break
    listed = [{"trial": a.trial, "step": a.step, "known": a.known, "answered": a.answered} for a in chosen]
    if not chosen or pictures <= 0 or not available():
        return listed
    from .plot import plot_problem, plot_sequence

    out_dir = folder / "plots" / "misses"
    out_dir.mkdir(parents=True, exist_ok=True)
    by_id = {
        s.id: s for s in _sequences_by_id(folder / "sequences.jsonl", {a.trial for a in chosen})
    }
    made = []
    for n, a in enumerate(chosen, 1):
        seq = by_id.get(a.trial)
        if seq is None or n > pictures:
            made.append(listed[n - 1])
            continue
        path = out_dir / f"miss-{n}.png"
        if len(seq) > 60:  # a whole episode: the problem alone
            plot_problem(path, seq.problems[a.step], seq.header.team, f"{a.trial} step {a.step}:")
        else:
            plot_sequence(path, seq, seq.header.team)
        made.append(
            {
                "trial": a.trial,
                "step": a.step,
                "known": a.known,
                "answered": a.answered,
                "picture": str(path.relative_to(folder)),
            }
        )
    return made
