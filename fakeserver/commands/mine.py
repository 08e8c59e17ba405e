"""``fakeserver mine``: problems of interest in a secondary case base (paper section 4)."""

from __future__ import annotations

from .common import load_casebase

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "mine", help="problems of interest in a secondary case base (paper section 4)"
    )
    p.add_argument("--primary", required=True)
    p.add_argument("--secondary", required=True)
    p.add_argument(
        "--threshold",
        type=float,
        required=True,
        help="uncovered: best primary similarity below this",
    )
    p.add_argument(
        "--rare-below",
        type=float,
        required=True,
        help="rare: action share of the primary below this",
    )
    p.add_argument("-o", "--output", required=True)


def main(args, rcss_words: list[str]) -> int:
    from sequences.active.mining import mine, write_problems

    primary = load_casebase(args.primary)
    secondary = load_casebase(args.secondary)
    if primary is None or secondary is None:
        return 1
    found = mine(primary, secondary, args.threshold, args.rare_below)
    write_problems(
        args.output,
        found,
        secondary,
        {
            "primary": args.primary,
            "secondary": args.secondary,
            "threshold": args.threshold,
            "rare_below": args.rare_below,
        },
    )
    n_unc = sum("uncovered" in p.reasons for p in found)
    n_rare = sum("rare" in p.reasons for p in found)
    print(
        f"{len(found)} problems of interest in {len(secondary)} secondary cases: "
        f"{n_unc} uncovered (similarity < {args.threshold}), {n_rare} rare (share < {args.rare_below}); wrote {args.output}"
    )
    return 0
