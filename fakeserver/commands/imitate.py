"""``fakeserver imitate``: a case-based player for any rcssserver (runtime identification),
or, with ``--offline``, how good a case base is on held-out cases."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from sequences.cases.storage import write_output

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "imitate",
        help="play from a case base and log what it does not cover; --offline: score a case base",
    )
    p.add_argument("--case-base", required=True)
    p.add_argument("--threshold", type=float, default=0.8, help="T: a stimulus with no case this similar is uncovered")
    p.add_argument("--k", type=int, default=1, help="nearest cases that vote for the action")
    p.add_argument(
        "--adapt",
        choices=["direction", "none"],
        default="direction",
        help="adapt a turn's, kick's or dash's direction to its reference object (default), or reuse as it is",
    )
    p.add_argument("--candidates", type=int, default=512, help="the search's prefilter size")
    online = p.add_argument_group("playing (the default)")
    online.add_argument("--host", default="127.0.0.1")
    online.add_argument("--port", type=int, default=6000)
    online.add_argument("--team", default="Imitator")
    online.add_argument("--players", type=int, default=1)
    online.add_argument("--goalie", action="store_true", help="the first player is the goalie")
    online.add_argument("--version", type=int, default=19)
    online.add_argument("--act-after", type=float, default=40.0, help="ms after the sense_body to act in a cycle without a see")
    online.add_argument(
        "--view",
        choices=["auto", "narrow", "normal", "wide"],
        default="auto",
        help="the view width asked for (auto: the case base's most common, as its expert saw)",
    )
    online.add_argument("--log-uncovered", default=None, help="the problems file for stimuli below T")
    online.add_argument("--max-seconds", type=float, default=3600.0)
    online.add_argument("--status-every", type=float, default=0.0, help="a status line every this many seconds")
    online.add_argument("--summary", default=None, help="write the summary as JSON here")
    off = p.add_argument_group("offline (--offline)")
    off.add_argument("--offline", action="store_true")
    off.add_argument("--test", nargs="+", default=None, help="test traces or case bases")
    off.add_argument("--split", type=float, default=None, help="hold out each episode's last part (0.5: the second half)")
    off.add_argument("--json", default=None, help="write the report as JSON here")
    off.add_argument("--plot", default=None, help="draw coverage against T (PNG)")


def load_case_bases(paths: list[str]):
    """Test cases from traces, case logs or case bases."""
    from sequences.cases.case import CaseBase
    from sequences.cases.textfiles import SequenceFileError, iter_file_lines

    from ..bridge.importer import import_any
    from .common import load_casebase

    episodes = []
    traces = []
    for p in paths:
        try:
            head = next(iter(iter_file_lines(p)), (0, ""))[1][:200]  # gzip or not
        except SequenceFileError:
            head = ""  # a trace's problems are said by its import
        if '"kind": "casebase"' in head or '"kind":"casebase"' in head:
            cb = load_casebase(p)
            if cb is None:
                return None
            episodes += list(cb.episodes)
        else:
            traces.append(p)
    if traces:
        cb, reports = import_any(traces)
        for rep in reports:  # a bad trace is said in one line, and nothing runs
            bad = len(rep.errors)
            if bad:
                lineno, msg = rep.errors[0]
                more = f" ({bad - 1} more bad lines)" if bad > 1 else ""
                raise SequenceFileError(rep.source, lineno, "line", f"{msg}{more}")
            if not rep.cases:
                raise SequenceFileError(rep.source, 0, "file", "no cases in it")
        episodes += list(cb.episodes)
    return CaseBase(tuple(episodes))


def main(args, rcss_words: list[str]) -> int:
    from sequences.active.imitation import Imitator

    from .common import load_casebase
    from .plots import refused

    if args.plot and refused("imitate --plot"):
        return 2
    if args.k < 1 or not 0.0 <= args.threshold <= 1.0:
        print("fakeserver imitate: --k is at least 1 and --threshold in [0, 1]", file=sys.stderr)
        return 2
    cb = load_casebase(args.case_base)
    if cb is None:
        return 1
    if args.offline:
        return _offline(args, cb)
    if args.players < 1 or args.players > 11:
        print("fakeserver imitate: --players is 1 to 11", file=sys.stderr)
        return 2
    from expert_adapters.imitator import run_players
    from sequences.store.search import CaseIndex

    imitator = Imitator(CaseIndex(cb), args.threshold, args.k, args.adapt, args.candidates)
    view = args.view
    if view == "auto":
        widths = cb.field_counts("body.view_width")
        view = widths.most_common(1)[0][0] if widths else "normal"
    print(
        f"imitate: {len(cb)} cases; {args.players} player(s) of {args.team} to {args.host}:{args.port}, "
        f"v{args.version}, view {view}, T {args.threshold}, k {args.k}, adapt {args.adapt}",
        flush=True,
    )
    summary = run_players(
        imitator,
        args.host,
        args.port,
        args.team,
        args.players,
        args.goalie,
        args.version,
        args.act_after,
        view,
        args.log_uncovered,
        args.max_seconds,
        args.status_every,
    )
    if args.summary:
        write_output(Path(args.summary), json.dumps(summary, indent=1) + "\n")
    if args.log_uncovered:
        print(f"wrote {args.log_uncovered}: {summary['uncovered']} uncovered stimuli")
    return 0 if summary["decisions"] or not any(p["unum"] is None for p in summary["players"]) else 1


def _offline(args, cb) -> int:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from sequences.active.imitation import (
        Imitator,
        labelled_cases,
        offline_evaluation,
        split_by_time,
    )
    from sequences.experiments.evaluation import format_table
    from sequences.store.search import CaseIndex

    if (args.test is None) == (args.split is None):
        print("fakeserver imitate --offline: give --test TRACE... or --split FRACTION", file=sys.stderr)
        return 2
    if args.split is not None:
        try:
            train, test = split_by_time(cb, args.split)
        except ValueError as exc:
            print(f"fakeserver imitate: --split: {exc}", file=sys.stderr)
            return 2
        source = f"{args.case_base}, each episode's last {1 - args.split:.0%} held out"
    else:
        train, test = cb, load_case_bases(args.test)
        if test is None:
            return 1
        source = ", ".join(args.test)
    cases = labelled_cases(test)
    if not cases or not len(train):
        print("fakeserver imitate: nothing to test on, or nothing to learn from", file=sys.stderr)
        return 1
    imitator = Imitator(CaseIndex(train), args.threshold, args.k, args.adapt, args.candidates)
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        transient=True,
        disable=not sys.stderr.isatty(),
    ) as bar:
        task = bar.add_task("imitating", total=len(cases))
        report = offline_evaluation(imitator, cases, progress=lambda n: bar.update(task, completed=n))
    print(f"offline imitation: {len(train)} cases learnt from, {len(cases)} test cases ({source})")
    print(f"k {args.k}, adapt {args.adapt}; {report.seconds:.1f} s ({1000 * report.seconds / len(cases):.2f} ms a case)")
    print(format_table(report.evaluation))
    print("")
    print(f"coverage at T {args.threshold}: {report.coverage:.3f}")
    print("T      " + " ".join(f"{t:5.2f}" for t, _c in report.sweep))
    print("cover  " + " ".join(f"{c:5.3f}" for _t, c in report.sweep))
    if args.json:
        write_output(Path(args.json), json.dumps(report.as_json(), indent=1) + "\n")
        print(f"wrote {args.json}")
    if args.plot:
        from .plots import coverage_plot

        coverage_plot(args.plot, [("case base", report.sweep)], args.threshold)
        print(f"wrote {args.plot}")
    return 0
