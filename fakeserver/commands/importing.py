"""``fakeserver import``: traces (.lsf, .jsonl, gzip or not) and case logs to a case base."""

from __future__ import annotations

import sys

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "import", help="traces (.lsf, .jsonl, gzip or not) or case logs to a case base"
    )
    p.add_argument("traces", nargs="+")
    p.add_argument("-o", "--output", required=True, help="the case base to write (JSON lines)")


def main(args, rcss_words: list[str]) -> int:
    from sequences.case import write_casebase

    from ..bridge.importer import import_any

    cb, reports = import_any(args.traces)
    errors = 0
    for rep in reports:
        actions = ", ".join(f"{k} {v}" for k, v in sorted(rep.actions.items()))
        print(f"{rep.source}: {rep.lines} lines, {rep.cases} cases ({actions})")
        if rep.commands:
            cmds = ", ".join(f"{k} {v}" for k, v in sorted(rep.commands.items()))
            print(
                f"  body commands in the trace: {cmds}; {rep.dropped_second_commands} not first in their cycle"
            )
        for lineno, msg in rep.errors:
            errors += 1
            print(f"  {rep.source}:{lineno}: {msg}", file=sys.stderr)
    write_casebase(args.output, cb)
    print(
        f"wrote {args.output}: {len(cb.episodes)} episodes, {len(cb)} cases"
        + (f"; {errors} bad lines reported above" if errors else "")
    )
    for e in cb.episodes:  # the names `fakeserver sequence --episode` takes
        times = f"times {e.cases[0].time}-{e.cases[-1].time}" if e.cases else "no cases"
        print(f"  episode {e.id}: {e.team} {e.side} {e.unum}, {len(e.cases)} cases, {times}")
    return 0
