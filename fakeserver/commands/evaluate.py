"""``fakeserver evaluate``: precision, recall and F of a case log's answers."""

from __future__ import annotations

import json
import sys

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "evaluate", help="precision, recall and F of answers against known solutions"
    )
    p.add_argument("--answers", required=True, help="a case log of the daemon")
    p.add_argument(
        "--known",
        nargs="*",
        default=[],
        help="sequence files with the known answers (default: the answers recorded with each case)",
    )
    p.add_argument(
        "--actions",
        default=None,
        help="comma-separated actions to average over (default: those known)",
    )
    p.add_argument("--json", action="store_true")
    p.add_argument(
        "--roles", default="target", help="roles scored (default target; e.g. target,context)"
    )
    p.add_argument(
        "--pictures",
        default=None,
        metavar="DIR",
        help="draw the problems answered otherwise than known (fakeserver plot) into DIR",
    )
    p.add_argument("--most", type=int, default=20, help="at most N pictures (default 20)")


def main(args, rcss_words: list[str]) -> int:
    from sequences.cases.seqfile import SequenceFileError, read_sequences
    from sequences.experiments.evaluation import evaluate, format_table

    from .plots import refused

    if args.pictures and refused("evaluate --pictures"):
        return 2
    known = {}
    try:
        for path in args.known:
            for seq in read_sequences(path):
                for i, p in enumerate(seq.problems):
                    if p.answer is not None:
                        known[(seq.id, i)] = p.answer.name
    except SequenceFileError as exc:
        print(f"fakeserver evaluate: {exc}", file=sys.stderr)
        return 1
    from sequences.cases.caselog import read_caselog

    log = read_caselog(args.answers)
    if log.errors:
        more = f" ({len(log.errors) - 1} more bad lines)" if len(log.errors) > 1 else ""
        print(f"fakeserver evaluate: {log.errors[0]}{more}", file=sys.stderr)
        return 1
    if not log.cases:
        print(f"fakeserver evaluate: {args.answers}: no cases in it, nothing to score", file=sys.stderr)
        return 1
    pairs = []
    unmatched = 0
    wrong = []
    roles = set(args.roles.split(","))
    for rec in log.cases:
        if rec.role not in roles:
            continue
        if args.known:
            want = known.get((rec.sequence, rec.step))
        else:
            want = None if rec.answer is None else rec.answer.name
        if want is None:
            unmatched += 1
            continue
        pairs.append((want, rec.action.name))
        if want != rec.action.name:
            wrong.append((rec, want))
    actions = args.actions.split(",") if args.actions else None
    ev = evaluate(pairs, actions)
    drawn = _pictures(args.pictures, wrong[: max(0, args.most)]) if args.pictures else []
    if args.json:
        print(json.dumps({**ev.as_json(), "without_known_answer": unmatched, "pictures": drawn}, indent=2))
    else:
        print(format_table(ev))
        if unmatched:
            print(f"({unmatched} cases had no known answer and were not counted)")
        for d in drawn:
            print(f"{d['sequence']} step {d['step']}: known {d['known']}, answered {d['answered']}: {d['picture']}")
    return 0


def _pictures(folder, wrong) -> list[dict]:
    """Each case answered otherwise than known drawn as the expert was shown it."""
    from pathlib import Path

    from .plot import plot_problem

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    made = []
    for n, (rec, want) in enumerate(wrong, 1):
        path = out / f"case-{n}.png"
        plot_problem(path, rec.problem, rec.client.team, f"{rec.sequence} step {rec.step}, known {want}, answered {rec.action.name}:")
        made.append({"sequence": rec.sequence, "step": rec.step, "known": want, "answered": rec.action.name,
                     "picture": str(path)})
    return made
