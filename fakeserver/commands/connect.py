"""``fakeserver connect``: connecting sequences to problems of interest (Algorithm 1, or\nthe world walked: ``--method world``)."""

from __future__ import annotations

import sys

from ..bridge.connecting import connector_for
from .common import add_method_arg, load_casebase

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "connect", help="connecting sequences to problems of interest (Algorithm 1)"
    )
    p.add_argument("--case-base", required=True)
    p.add_argument(
        "--problems", required=True, help="a problems file (fakeserver mine) or a sequence file"
    )
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--mode", choices=["absolute", "relative"], default="absolute")
    p.add_argument(
        "--context", type=int, default=0, help="real cases before the nearest one, as warm-up"
    )
    p.add_argument(
        "--last-see",
        action="store_true",
        help="a problem of interest without a see that carries its lead (fakeserver mine writes "
        "it: the see its player last had, and the see-less cycles since) is connected to that "
        "see, in its cycle, and runs on, clock going, to the problem",
    )
    add_method_arg(p)
    p.add_argument("-o", "--output", required=True)


def main(args, rcss_words: list[str]) -> int:
    from sequences.active.mining import read_problems
    from sequences.cases.seqfile import SequenceFileError, write_sequences
    from sequences.connecting.build import connect_problems
    from sequences.store.search import CaseIndex

    cb = load_casebase(args.case_base)
    if cb is None:
        return 1
    try:
        targets = read_problems(args.problems)
    except (SequenceFileError, OSError) as exc:
        print(f"fakeserver connect: {exc}", file=sys.stderr)
        return 1
    if not 0 < args.alpha <= 1:
        print("fakeserver connect: --alpha must be in (0, 1]", file=sys.stderr)
        return 2
    try:
        connector = connector_for(args.method, cb, args.loop_target, args.loop_pull)
    except ValueError as exc:
        print(f"fakeserver connect: {exc}", file=sys.stderr)
        return 2
    index = CaseIndex(cb)
    sequences = connect_problems(
        index, [(pid, p) for pid, p, _rec in targets], args.alpha, args.context, args.mode,
        connector=connector,
        leads=[rec.get("lead", ()) if args.last_see else () for _pid, _p, rec in targets],
    )
    write_sequences(args.output, sequences)
    lengths = [len(s) for s in sequences]
    print(
        f"wrote {args.output}: {len(sequences)} sequences, {sum(lengths)} problems"
        + (f" ({min(lengths)}-{max(lengths)} each)" if lengths else "")
    )
    return 0
