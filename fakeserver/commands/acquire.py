"""``fakeserver acquire``: the active loop, round after round, in a campaign folder.

One round: identify problems of interest (mining a secondary case base, and runtime problems
files written by ``fakeserver imitate``), connect each to its nearest case, present them to
the expert through the daemon (the ``run`` machinery), add the expert's answers as new cases
(episode ``active-rN``), and measure coverage and offline imitation F on a held-out test set,
before and after. See ``docs/acquire.md``.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

from sequences.cases.storage import write_output
from sequences.cases.textfiles import read_json_file

from .engine import add_expert_arguments, settings_from_args

__all__ = ["add_parser", "main", "present_round", "rare_answers"]


def add_parser(sub) -> None:
    p = sub.add_parser("acquire", help="the active loop: identify, connect, present, learn, measure (rounds)")
    p.add_argument("--case-base", required=True, help="the first case base")
    add_expert_arguments(p)
    p.add_argument("--secondary", nargs="+", default=None, help="a secondary case base or traces to mine")
    p.add_argument("--problems", nargs="+", default=None, help="runtime problems files (fakeserver imitate --log-uncovered)")
    p.add_argument("--test", nargs="+", default=None, help="held-out test traces or case bases")
    p.add_argument("--split", type=float, default=None, help="hold out each episode's last part of the first case base")
    p.add_argument("--threshold", type=float, default=0.8)
    p.add_argument("--rare-below", type=float, default=0.05)
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--context", type=int, default=0, help="real cases before each connection")
    p.add_argument(
        "--last-see",
        action="store_true",
        help="a problem without a see is connected to the see its player last had, in that see's "
        "cycle, and runs on, clock going, to it (mined ones from the secondary case base; "
        "runtime ones where their file carries the lead)",
    )
    p.add_argument("--max-problems", type=int, default=100, help="problems put to the expert a round")
    p.add_argument("--connecting-cases", action="store_true", help="add the answers to connecting problems too")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--k", type=int, default=1)
    p.add_argument("--adapt", choices=["direction", "none"], default="direction")
    p.add_argument("-o", "--output", required=True, help="the campaign folder")
    p.add_argument("--resume", action="store_true", help="go on in an existing campaign folder")


def _fail(msg: str, code: int = 2) -> int:
    print(f"fakeserver acquire: {msg}", file=sys.stderr)
    return code


def main(args, rcss_words: list[str]) -> int:
    from sequences.store.arrow import drop_parts, open_store
    from sequences.store.opening import save_casebase
    from sequences.store.search import CaseIndex

    if args.rounds < 1 or args.max_problems < 1:
        return _fail("--rounds and --max-problems are at least 1")
    try:
        settings = settings_from_args(args, rcss_words)
    except ValueError as exc:
        return _fail(str(exc))
    if (args.test is None) == (args.split is None):
        return _fail("give --test TRACE... or --split FRACTION for the held-out test set")
    if args.secondary is None and args.problems is None:
        return _fail("give --secondary (to mine) and/or --problems (runtime problems files)")
    camp = Path(args.output)
    state = camp / "campaign.json"
    if state.exists() and not args.resume:
        return _fail(f"{camp} holds a campaign already: --resume to go on, or another folder")
    if state.exists():
        read_json_file(state)  # a damaged state is said, and left as it is, before anything runs
    inputs = _inputs(args)
    if isinstance(inputs, int):
        return inputs
    first, test, secondary, runtime = inputs
    setup = {k: v for k, v in vars(args).items() if k not in ("resume",)}
    camp.mkdir(parents=True, exist_ok=True)
    if not state.exists():
        write_output(state, json.dumps({"setup": setup, "started": time.time()}, indent=1) + "\n")
    rows = []
    store = camp / "casebase.arrow"  # the first case base; each round appends its answers as a part
    if not store.exists():
        save_casebase(store, first)
    cb = open_store(store, parts=0).casebase()
    index = None  # the search over cb, built once per case base (a round's start and its measure)
    r0 = camp / "round-0.json"
    if args.resume and r0.exists():
        rows.append(read_json_file(r0))
    else:
        index = CaseIndex(cb)
        rows.append(_measure(0, index, test, args, {"added": 0}))
        write_output(r0, json.dumps(rows[0], indent=1) + "\n")
    _say(rows[0])
    for r in range(1, args.rounds + 1):
        rd = camp / f"round-{r}"
        done = rd / "done.json"
        if args.resume and done.exists():
            rows.append(read_json_file(done))
            cb, index = open_store(store, parts=r).casebase(), None
            print(f"round {r}: done before, kept")
            continue
        if rd.exists():
            shutil.rmtree(rd)  # an interrupted round is presented again from its start
        drop_parts(store, r - 1)  # and its answers, if they were appended, go with it
        rd.mkdir(parents=True)
        row, cb, index = _round(r, rd, cb, index or CaseIndex(cb), secondary, runtime, test, args, settings, store)
        write_output(done, json.dumps(row, indent=1) + "\n")
        rows.append(row)
        _say(row)
    _report(camp, rows, args)
    print(f"wrote {camp / 'report.md'}")
    return 0


def _inputs(args):
    """(first case base, held-out test set, secondary case base or None, runtime problems),
    or the exit code once the error is said."""
    from sequences.active.imitation import split_by_time
    from sequences.active.mining import read_problems

    from .common import load_casebase
    from .imitate import load_case_bases

    first = load_casebase(args.case_base)
    if first is None:
        return 1
    if args.split is not None:
        try:
            first, test = split_by_time(first, args.split)
        except ValueError as exc:
            return _fail(f"--split: {exc}")
    else:
        test = load_case_bases(args.test)
        if test is None:
            return 1
    secondary = load_case_bases(args.secondary) if args.secondary else None
    if args.secondary and secondary is None:
        return 1
    runtime = [p for path in args.problems or () for p in read_problems(path)]
    return first, test, secondary, runtime


def _say(row: dict) -> None:
    print(
        f"round {row['round']}: {row['cases']} cases ({row['added']} added), coverage {row['coverage']:.3f} "
        f"at T {row['threshold']}, offline global F {row['global_f']:.3f}",
        flush=True,
    )


def _measure(r: int, index, test, args, extra: dict) -> dict:
    """The held-out test set against the case base ``index`` searches."""
    from sequences.active.imitation import Imitator, labelled_cases, offline_evaluation

    rep = offline_evaluation(Imitator(index, args.threshold, args.k, args.adapt), labelled_cases(test))
    return {
        "round": r,
        "cases": len(index),
        "threshold": args.threshold,
        "coverage": rep.coverage,
        "global_f": rep.evaluation.global_f,
        "f": {s.action: s.f for s in rep.evaluation.scores},
        "sweep": [list(x) for x in rep.sweep],
        "test_cases": rep.cases,
        **extra,
    }


def _round(r, rd: Path, cb, index, secondary, runtime, test, args, settings, store: Path):
    """One round from the case base ``cb`` (``index`` searches it); returns its row, the
    grown case base (its answers appended to ``store`` as part ``r``) and the search over that."""
    from collections import Counter

    from sequences.active.acquire import answers_as_episodes
    from sequences.active.mining import ProblemOfInterest, ProblemsWriter
    from sequences.cases.case import CaseBase, write_casebase
    from sequences.cases.caselog import read_caselog
    from sequences.cases.seqfile import write_sequences
    from sequences.connecting.build import connect_problems
    from sequences.store.arrow import append_store, open_store
    from sequences.store.search import CaseIndex

    from .daemons import case_logs_of

    started = time.monotonic()
    targets = _targets(r, rd, cb, index, secondary, runtime, args)
    if not targets:
        print(f"round {r}: nothing left to ask (no problem of interest)")
        append_store(store, [])  # an empty part: part r is round r's, always
        return _measure(r, index, test, args, {"added": 0, "targets": 0}), cb, index
    with ProblemsWriter(rd / "problems.jsonl", {"source": "acquire", "round": r}, len(targets)) as out:
        for t in targets:
            out.write(
                ProblemOfInterest(t.source, 0, t.problem.time, t.reasons, t.best_similarity, None, "none", 0.0, t.team),
                t.problem,
                t.lead,
            )
    seqs = []
    episodes = {} if secondary is None else {e.id: e for e in secondary.episodes}
    for team in sorted({t.team for t in targets}, key=str):
        mine_ = [t for t in targets if t.team == team]
        ages, befores = zip(*(_mode_history_of(t, episodes) for t in mine_), strict=True)
        seqs += connect_problems(
            index, [(t.id, t.problem) for t in mine_], args.alpha, args.context, team=team,
            leads=[t.lead if args.last_see else () for t in mine_],
            mode_ages=list(ages), modes_before=list(befores),
        )
    write_sequences(rd / "sequences.jsonl", seqs)
    print(f"round {r}: {len(targets)} problems ({sum('rare' in t.reasons for t in targets)} rare), "
          f"{sum(len(s) for s in seqs)} problems presented with the connections", flush=True)
    with (rd / "run.txt").open("w", encoding="utf-8") as run_out:
        result = present_round(settings, rd, run_out, given_team=args.team)
    print(f"round {r}: {result.get('cases')} cases logged ({rd / 'run.txt'} has the run's summary)", flush=True)
    records = [c for path in case_logs_of(rd / "cases.jsonl") for c in read_caselog(path).cases]
    by_id = {t.id: t for t in targets}
    episodes = answers_as_episodes(r, records, by_id, args.connecting_cases, args.expert)
    write_casebase(rd / "added.jsonl", CaseBase(tuple(episodes)))
    append_store(store, [e for e in episodes if e.cases])  # the store is not written again
    cb = open_store(store, parts=r).casebase()
    index = CaseIndex(cb)
    rare_targets = {t.id: t for t in targets if "rare" in t.reasons}
    asked, answered = rare_answers(records, rare_targets)
    row = _measure(
        r,
        index,
        test,
        args,
        {
            "added": sum(len(e.cases) for e in episodes),
            "targets": len(targets),
            "uncovered_targets": sum("uncovered" in t.reasons for t in targets),
            "rare_targets": len(rare_targets),
            "rare_answered": {k: {"asked": asked[k], "answered_so": answered[k]} for k in sorted(asked, key=str)},
            "answers": dict(Counter(rec.action.name for rec in records if rec.role == "target")),
            "presented": result.get("cases"),
            "seconds": round(time.monotonic() - started, 1),
        },
    )
    return row, cb, index


def _targets(r, rd: Path, cb, index, secondary, runtime, args) -> list:
    """The round's problems of interest: mined from the secondary case base, and the runtime
    problems still below T against the case base as it is now; none asked before."""
    from sequences.active.acquire import select_targets
    from sequences.active.mining import mine
    from sequences.cases.problem import Problem
    from sequences.connecting.build import case_problems, see_lead

    mined = []
    if secondary is not None:
        episodes = {e.id: e for e in secondary.episodes}
        for poi in mine(cb, secondary, args.threshold, args.rare_below, index=index):
            cases = episodes[poi.episode].cases
            case, team = cases[poi.index], episodes[poi.episode].team
            lead = case_problems(see_lead(cases, poi.index), "connecting") if args.last_see else []
            # the secondary case's action is the known answer: the report counts how many rare
            # problems the expert answered with the rare action
            problem = Problem(case.scene, case.time, case.play_mode, "target", answer=case.action)
            mined.append((poi, problem, team, lead))
    still = []
    for pid, problem, rec in runtime:
        sim = index.best_similarity(problem.scene, rec.get("team"))
        if sim < args.threshold:
            still.append((pid, problem, {**rec, "best_similarity": sim}))
    return select_targets(r, mined, still, args.max_problems, asked=_asked_before(rd.parent, r))


def _mode_history_of(target, episodes: dict) -> tuple[int | None, str | None]:
    """How long a mined target's play mode had been in force in the secondary game it came
    from, and the mode it followed there (``episodes``: the secondary's by id); None, None
    for a runtime problem: not known."""
    from sequences.connecting.build import mode_history

    ep, _sep, ix = target.source.rpartition(":")
    episode = episodes.get(ep)
    if episode is None or not ix.isdigit() or int(ix) >= len(episode.cases):
        return None, None
    return mode_history(episode.cases, int(ix))


def rare_answers(records, rare_targets: dict):
    """What the expert answered to the rare problems, by the action mining found rare:
    (asked, answered so) counted by that action."""
    from collections import Counter

    answered: Counter = Counter()
    asked: Counter = Counter()
    for rec in records:
        t = rare_targets.get(rec.sequence.removeprefix("connect:"))
        if rec.role == "target" and t is not None:
            want = rec.answer.name if rec.answer is not None else None
            asked[want] += 1
            if rec.action.name == want:
                answered[want] += 1
    return asked, answered


def present_round(settings, rd: Path, out, given_team: str | None = None) -> dict:
    """A round's sequences presented through the engine (experts that exit started again,
    incomplete sequences presented again); the run's summary."""
    import attrs

    from .expert_settings import expert_team, sequence_teams
    from .run import run_loop

    seqs = [str(rd / "sequences.jsonl")]
    # the round's observed team, where the experts play as observed (a --team named is kept)
    settings = attrs.evolve(settings, team=expert_team(given_team, settings.as_observed, sequence_teams(seqs)))
    return run_loop(settings, seqs, str(rd / "cases.jsonl"), progress=sys.stderr.isatty(), out=out)


def _asked_before(camp: Path, r: int) -> set[str]:
    """The sources of the problems rounds 1 to r-1 put to the expert."""
    asked = set()
    for k in range(1, r):
        path = camp / f"round-{k}" / "problems.jsonl"
        if path.exists():
            for line in path.read_text(encoding="utf-8").splitlines()[1:]:
                asked.add(json.loads(line)["episode"])
    return asked


def _report(camp: Path, rows: list[dict], args) -> None:
    from .plots import NOT_DRAWN, available, coverage_plot, rounds_plot

    write_output((camp / "rounds.json"), json.dumps(rows, indent=1) + "\n")
    if available():
        rounds_plot(camp / "rounds.png", rows)
        coverage_plot(camp / "coverage.png", [(f"round {x['round']}", [tuple(s) for s in x["sweep"]]) for x in rows], args.threshold)
    actions = sorted({a for x in rows for a in x["f"]})
    lines = [
        "# Active case acquisition",
        "",
        f"Expert `{args.expert}`; first case base `{args.case_base}`; threshold T = {args.threshold}; "
        f"rare: share below {args.rare_below}; alpha {args.alpha}; at most {args.max_problems} problems a round; "
        f"test set: {'each episode held out after ' + format(args.split, 'g') if args.split is not None else ', '.join(args.test)}.",
        "",
        "| round | cases | added | problems (uncovered / rare) | rare answered as rare | coverage at T | global F | "
        + " | ".join(f"F {a}" for a in actions)
        + " |",
        "| --- | --- | --- | --- | --- | --- | --- | " + " | ".join("---" for _a in actions) + " |",
    ]
    for x in rows:
        rare = x.get("rare_answered") or {}
        rare_txt = ", ".join(f"{k}: {v['answered_so']} of {v['asked']}" for k, v in rare.items()) or ""
        probs = f"{x.get('targets', 0)} ({x.get('uncovered_targets', 0)} / {x.get('rare_targets', 0)})" if x["round"] else ""
        lines.append(
            f"| {x['round']} | {x['cases']} | {x['added']} | {probs} | {rare_txt} | {x['coverage']:.3f} | {x['global_f']:.3f} | "
            + " | ".join(f"{x['f'].get(a, 0.0):.3f}" for a in actions)
            + " |"
        )
    pictures = (
        ["![coverage and F per round](rounds.png)", "", "![coverage against T, per round](coverage.png)"]
        if available()
        else [NOT_DRAWN]
    )
    lines += [
        "",
        *pictures,
        "",
        "Each round's folder holds its problems (`problems.jsonl`), the sequences presented "
        "(`sequences.jsonl`), the expert's case log (`cases.jsonl`) and the cases added (`added.jsonl`); "
        "`casebase.arrow` is the first case base and `casebase.arrow.parts/part-00000N.arrow` the cases round N added "
        "(`fakeserver casebase convert casebase.arrow CB.jsonl --parts N`: the case base after round N).",
    ]
    write_output((camp / "report.md"), "\n".join(lines) + "\n")
