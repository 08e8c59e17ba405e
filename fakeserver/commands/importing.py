"""``fakeserver import``: traces (.lsf, .jsonl, gzip or not) and case logs to a case base."""

from __future__ import annotations

import sys

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "import", help="traces (.lsf, .jsonl, gzip or not) or case logs to a case base"
    )
    p.add_argument("traces", nargs="+")
    p.add_argument("-o", "--output", required=True, help="the case base to write: .arrow or .parquet a store, else JSON lines")
    p.add_argument(
        "--keep-going",
        action="store_true",
        help="import the lines that can be read and report the rest (default: a bad line, or "
        "a gzip cut short, stops the import and nothing is written)",
    )


def main(args, rcss_words: list[str]) -> int:
    from sequences.store.opening import save_casebase

    from ..bridge.importer import import_any

    cb, reports = import_any(args.traces)
    bad = [(rep.source, lineno, msg) for rep in reports for lineno, msg in rep.errors]
    if bad and not args.keep_going:
        source, lineno, msg = bad[0]
        more = f"; {len(bad) - 1} more bad lines" if len(bad) > 1 else ""
        print(
            f"fakeserver import: {source}:{lineno}: {msg}{more} (nothing written; --keep-going "
            "imports the lines that can be read)",
            file=sys.stderr,
        )
        return 1
    empty = [rep.source for rep in reports if rep.cases == 0]
    if empty:
        print(f"fakeserver import: {empty[0]}: no cases in it (nothing written)", file=sys.stderr)
        return 1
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
    save_casebase(args.output, cb)
    print(
        f"wrote {args.output}: {len(cb.episodes)} episodes, {len(cb)} cases"
        + (f"; {errors} bad lines reported above" if errors else "")
    )
    for e in cb.episodes:  # the names `fakeserver sequence --episode` takes
        times = f"times {e.cases[0].time}-{e.cases[-1].time}" if e.cases else "no cases"
        print(f"  episode {e.id}: {e.team} {e.side} {e.unum}, {len(e.cases)} cases, {times}")
    return 0
