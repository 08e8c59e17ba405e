"""``fakeserver sequence``: a stretch of an observed episode as a sequence with known answers."""

from __future__ import annotations

import sys

from .common import load_casebase

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sequence", help="a stretch of an observed episode as a sequence with known answers"
    )
    p.add_argument("--case-base", required=True)
    p.add_argument("--episode", required=True)
    p.add_argument("--from", dest="t_from", type=int, required=True)
    p.add_argument("--to", dest="t_to", type=int, required=True)
    p.add_argument("--order", choices=["original", "random", "reverse"], default="original")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--cut", type=int, default=0, help="cut K cases out of every --every (default 2K)"
    )
    p.add_argument("--every", type=int, default=None)
    p.add_argument("--connect", action="store_true", help="bridge the cut gaps with connectors")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--timing", choices=["follow", "recorded"], default="follow")
    p.add_argument(
        "--context", type=int, default=0, help="cases before --from as warm-up (not scored)"
    )
    p.add_argument("--id", default=None)
    p.add_argument("-o", "--output", required=True)


def main(args, rcss_words: list[str]) -> int:
    import attrs

    from sequences.build import episode_stretch
    from sequences.seqfile import write_sequences

    cb = load_casebase(args.case_base)
    if cb is None:
        return 1
    try:
        seq = episode_stretch(
            cb,
            args.episode,
            args.t_from,
            args.t_to,
            args.order,
            args.seed,
            args.cut,
            args.every,
            args.connect,
            args.alpha,
            args.id,
            args.context,
        )
    except (KeyError, ValueError) as exc:
        print(f"fakeserver sequence: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        return 1
    seq = attrs.evolve(seq, header=attrs.evolve(seq.header, timing=args.timing))
    write_sequences(args.output, [seq])
    roles = {}
    for p in seq.problems:
        roles[p.role] = roles.get(p.role, 0) + 1
    print(
        f"wrote {args.output}: {seq.id}, {len(seq)} problems ({', '.join(f'{k} {v}' for k, v in roles.items())})"
    )
    return 0
