"""``fakeserver gamelog``: case logs to game logs (``.rcg``) that rcssmonitor replays, one an
expert: what each was shown, cycle by cycle, placed on the field, with the sequence, the
step's role and the answer as messages (:mod:`fakeserver.core.gamelog`).

    fakeserver gamelog cases.jsonl -o game-logs/          # game-logs/TEAM-l7.rcg ...
    rcssmonitor game-logs/TEAM-l7.rcg

Campaigns (``run``, ``acquire``, ``experiment``) write theirs into their folder's
``game-logs/`` when they are done presenting; rcssserver-style options set the parameters
the header carries (those the daemon ran with; rcssserver 19's defaults otherwise).
"""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["add_parser", "main", "write_game_logs", "sequence_teams"]

BATCH = 512  # an expert's records placed at once


def add_parser(sub) -> None:
    p = sub.add_parser(
        "gamelog", help="case logs to game logs (.rcg) for rcssmonitor, one an expert"
    )
    p.add_argument("caselogs", nargs="+", help="case logs of the daemon (gzip or not)")
    p.add_argument("-o", "--output", required=True, help="the folder for the .rcg files")
    p.add_argument("--version", type=int, default=6, choices=(5, 6), help="text log version")
    p.add_argument(
        "--keep-going",
        action="store_true",
        help="leave out a case log line that cannot be read (said on stderr) instead of stopping",
    )
    p.add_argument(
        "--sequences",
        nargs="*",
        default=[],
        help="the sequence files presented: their headers name the observer's team in the "
        "problems' sees (default: each expert's own team name)",
    )


def write_game_logs(
    caselogs, out: Path, params, version: int = 6, teams: dict | None = None,
    keep_going: bool = False,
) -> list[tuple[Path, int]]:  # fmt: skip
    """One ``.rcg`` an expert of these case logs in ``out`` (each written whole, or not at
    all); ``params``: the header's parameter texts (:func:`~fakeserver.core.monitor.monitor_params`);
    ``teams``: sequence id -> the observer's team name in its problems (the sequence
    header's ``team``). Returns each file and its shows. A case log line that cannot be
    read raises its SequenceFileError (no game log is left half-written), or with
    ``keep_going`` is left out, said on stderr; a file that cannot be read at all raises."""
    import contextlib

    from sequences.cases.caselog import CaseRecord, iter_caselog
    from sequences.cases.storage import atomic_output

    from ..core.gamelog import GameLog, expert_file

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    teams = teams or {}
    logs, files, waiting = {}, {}, {}
    with contextlib.ExitStack() as stack:

        def flush(key) -> None:
            files[key].write(logs[key].records(waiting.pop(key, []), teams.get))

        for path in caselogs:
            for rec in iter_caselog(path):
                if isinstance(rec, Exception):
                    if not keep_going or not getattr(rec, "line", 0):
                        raise rec
                    print(f"fakeserver gamelog: {rec} (left out)", file=sys.stderr)
                    continue
                if not isinstance(rec, CaseRecord):
                    continue
                c = rec.client
                key = (c.team, c.side, c.unum, c.seat)
                if key not in logs:
                    logs[key] = GameLog(c.team, c.side or "l", c.unum, params, version=version)
                    files[key] = stack.enter_context(atomic_output(out / expert_file(*key)))
                    files[key].write(logs[key].header())
                waiting.setdefault(key, []).append(rec)
                if len(waiting[key]) >= BATCH:
                    flush(key)
        for key in list(waiting):
            flush(key)
    return [(out / expert_file(*k), logs[k].shows) for k in logs]


def sequence_teams(paths) -> dict[str, str]:
    """Sequence id -> its header's team, from sequence files (their header lines only)."""
    from sequences.cases.seqfile import read_headers

    return {h.id: h.team for path in paths for h in read_headers(path) if h.team}


def main(args, rcss_words: list[str]) -> int:
    from ..core.monitor import monitor_params
    from ..core.options import parse_rcss_options

    teams = sequence_teams(args.sequences)
    made = write_game_logs(
        args.caselogs, Path(args.output), monitor_params(parse_rcss_options(rcss_words)), args.version, teams,
        args.keep_going,
    )
    if not made:
        print(f"fakeserver gamelog: {', '.join(args.caselogs)}: no case records in it", file=sys.stderr)
        return 1
    for path, shows in made:
        print(f"wrote {path}: {shows} cycles")
    return 0
