"""``fakeserver run``: the loop in one command.

Starts the daemon, launches the experts (a preset or a command template, see
:mod:`expert_adapters.adapter`), waits until each has connected, presents the sequences
through the presentation engine (:mod:`.engine`: experts that exit are started again,
sequences that ended incomplete presented again), shows a progress bar while they run, then
stops everything (the experts first, terminate then kill, only the processes it started) and
prints a summary: cases logged, each sequence's state, and precision/recall/F against the
known answers when the sequences carry them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import attrs

from sequences.cases.caselog import read_caselog
from sequences.experiments.evaluation import evaluate, format_table

from .daemons import Engines, case_logs_of
from .engine import (
    ExpertSettings,
    ProgressBar,
    add_expert_arguments,
    free_port,
    settings_from_args,
    sigterm_as_interrupt,
)
from .expert_settings import sequence_teams

__all__ = ["run_loop", "free_port", "add_parser", "main"]


def run_loop(
    settings: ExpertSettings,
    sequences: list[str],
    case_log: str,
    *,
    logdir: str | None = None,
    progress: bool = True,
    out=None,
) -> dict:
    """Present ``sequences`` to the experts ``settings`` name and summarise the case log;
    stopped cleanly by SIGTERM as by Ctrl-C."""
    out = sys.stdout if out is None else out
    logdir = Path(logdir or Path(case_log).with_suffix(".logs"))
    game_logs = logdir / "game-logs"
    if settings.daemons is None:  # one case log, as the user named it, unless asked
        settings = attrs.evolve(settings, daemons=1)
    with sigterm_as_interrupt(), Engines(settings, Path(case_log), logdir, out, game_logs) as engine:
        with ProgressBar(progress, out) as bar:
            presented = engine.present(sequences, bar, logdir / "presented")
        feeds = engine.status_all()["feeds"]
    return summarise(case_log, feeds, presented, out)


def summarise(case_log, feeds: list[dict], presented, out) -> dict:
    """Cases logged, each sequence's state, and the scores where the answers are known."""
    cases = [c for path in case_logs_of(case_log) for c in read_caselog(path).cases]
    known = [
        (c.answer.name, c.action.name)
        for c in cases
        if c.answer is not None and c.role == "target"  # warm-ups are not scored
    ]
    result = {
        "cases": len(cases),
        "feeds": feeds,
        "restarts": presented.restarts,
        "silenced": presented.silenced,
        "presented_again": presented.presented_again,
        "unfinished": list(presented.unfinished),
    }
    print(f"{len(cases)} cases in {case_log}", file=out)
    for f in feeds:
        print(f"  {f['sequence']}: {f['state']}, {f['presented']}/{f['problems']}", file=out)
    if presented.restarts or presented.presented_again:
        print(
            f"  experts started again {presented.restarts} times ({presented.silenced} after falling "
            f"silent), sequences presented again "
            f"{presented.presented_again}, never whole {len(presented.unfinished)}",
            file=out,
        )
    if known:
        ev = evaluate(known)
        print(format_table(ev), file=out)
        result["global_f"] = ev.global_f
    return result


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="daemon, experts, sequences, cases: the loop in one command")
    add_expert_arguments(p)
    p.add_argument("--sequences", nargs="+", required=True)
    p.add_argument("-o", "--output", required=True, help="the case log")


def main(args, rcss_words: list[str]) -> int:
    from .common import check_sequence_files

    try:
        settings = settings_from_args(args, rcss_words, sequence_teams(args.sequences))
    except ValueError as exc:
        print(f"fakeserver run: {exc}", file=sys.stderr)
        return 2
    check_sequence_files(args.sequences)  # before a daemon or an expert starts
    try:
        run_loop(settings, args.sequences, args.output)
    except (RuntimeError, ValueError) as exc:
        print(f"fakeserver run: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print(f"fakeserver run: stopped ({exc or 'interrupted'}); experts and daemon stopped", file=sys.stderr)
        return 130
    return 0
