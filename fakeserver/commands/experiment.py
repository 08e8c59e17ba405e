"""``fakeserver experiment NAME``: the paper's Section 6, one command per experiment, in a
campaign folder (``docs/experiments.md``).

    fakeserver experiment connecting --case-base CB --expert helios --expert-dir DIR -o CAMP/
    fakeserver experiment merge CAMP-1/ CAMP-2/ CAMP-3/ -o CAMP/
    fakeserver experiment report CAMP/

The campaign folder holds everything needed to check and redo the figures::

    campaign.json          the design (experiment, seed, sizes, case base) and the shard
    sequences.jsonl        every trial of this shard (its header names experiment, condition, run)
    cases/attempt-N.jsonl  the case log of each presentation (``--resume`` adds one)
    presented/             sequences presented again after an expert exited
    logs/attempt-N/        the daemon's and the experts' logs
    report.md, report.json, plots/*.png

A campaign is designed once (seeded: the same options give the same trials) and presented
until every trial was answered whole; ``--resume`` presents only the trials no case log holds
whole. ``--shard K/N`` takes the K-th of N disjoint parts; ``merge`` joins the parts.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from sequences.seqfile import read_json_file
from sequences.storage import write_output

from .common import add_method_arg, connector_for, parse_env

__all__ = ["add_parser", "main", "run_campaign", "design_of", "score_campaigns"]

RUN_EXPERIMENTS = ("ordering", "connecting", "mining", "depth")
#: the design options of each experiment (what campaign.json records and --resume checks)
DESIGN = {
    "ordering": ("runs", "max_cases", "stretch", "timing"),
    "connecting": (
        "runs",
        "per_run",
        "alpha",
        "window",
        "remove",
        "score",
        "mode",
        "method",
        "timing",
    ),
    "mining": ("rare", "alpha", "context", "limit", "method", "timing"),
    "depth": ("runs", "targets", "depths", "timing"),
}


def _fail(msg: str, code: int = 2) -> int:
    print(f"fakeserver experiment: {msg}", file=sys.stderr)
    return code


def _expert_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--expert", required=True, help="a preset or a command template, as in run")
    p.add_argument("--expert-dir", default=None)
    p.add_argument("--cwd", default=None)
    p.add_argument("--env", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument(
        "--players", type=int, default=1, help="copies of the expert in one daemon (1..22)"
    )
    p.add_argument(
        "--team",
        default=None,
        help="the experts' team name (default: with --as-observed the observed team's, so that "
        "the scenes' teammates are the expert's; else Expert)",
    )
    p.add_argument("--goalie-first", action="store_true")
    p.add_argument("--clock", choices=["synch", "realtime"], default="synch")
    p.add_argument("--time-scale", type=float, default=1.0)
    p.add_argument(
        "--restart-between", action="store_true", help="fresh experts before every sequence"
    )
    p.add_argument(
        "--as-observed",
        action="store_true",
        help="each expert plays the observed player of the case base's episodes, in the observed game's setup",
    )
    p.add_argument(
        "--timeout", type=float, default=86400.0, help="seconds the presentation may take"
    )
    p.add_argument(
        "--shard", default=None, metavar="K/N", help="the K-th of N disjoint parts of the campaign"
    )
    p.add_argument("--resume", action="store_true", help="go on in an existing campaign folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--timing",
        choices=["follow", "recorded"],
        default="follow",
        help="real time: follow the expert's commands, or the recorded cycle lengths and "
        "offsets (what fidelity needs for experts on their own timer, docs/experts.md)",
    )
    p.add_argument("-o", "--output", required=True, help="the campaign folder")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "experiment", help="the paper's experiments, one command each, with a report"
    )
    esub = p.add_subparsers(dest="experiment", required=True)
    o = esub.add_parser(
        "ordering", help="episodes whole in original and in random order (Table 1, rows 1-2)"
    )
    o.add_argument("--case-base", required=True)
    o.add_argument("--runs", type=int, default=1)
    o.add_argument("--max-cases", type=int, default=None, help="each episode's first N cases only")
    o.add_argument(
        "--stretch",
        type=int,
        nargs=2,
        default=None,
        metavar=("FROM", "TO"),
        help="only the cases of these game times",
    )
    _expert_args(o)
    c = esub.add_parser("connecting", help="gaps bridged by Algorithm 1 or left open (Section 6.2)")
    c.add_argument("--case-base", required=True)
    c.add_argument("--runs", type=int, default=25)
    c.add_argument(
        "--per-run", type=int, default=100, help="sequences a run (each with and without)"
    )
    c.add_argument("--alpha", type=float, default=0.05)
    c.add_argument("--window", type=int, default=20, help="cases ending at the target")
    c.add_argument("--remove", type=int, nargs=2, default=[1, 10], metavar=("MIN", "MAX"))
    c.add_argument("--score", choices=["last", "every"], default="last")
    c.add_argument(
        "--mode",
        choices=["absolute", "relative"],
        default="absolute",
        help="what alpha bounds: a share of each attribute's range, or of its change (docs/connectors.md)",
    )
    add_method_arg(c)
    _expert_args(c)
    m = esub.add_parser(
        "mining",
        help="rare-action problems of a secondary case base against random ones (Section 6.3)",
    )
    m.add_argument("--case-base", required=True, help="the primary case base")
    m.add_argument("--secondary", required=True)
    m.add_argument("--rare", default="kick")
    m.add_argument("--alpha", type=float, default=0.05)
    m.add_argument("--context", type=int, default=0)
    m.add_argument(
        "--limit", type=int, default=None, help="at most N mined problems (and as many random)"
    )
    add_method_arg(m)
    _expert_args(m)
    d = esub.add_parser("depth", help="the target after 0, 1, 2, 4, ... cycles of context")
    d.add_argument("--case-base", required=True)
    d.add_argument("--runs", type=int, default=1)
    d.add_argument("--targets", type=int, default=100)
    d.add_argument("--depths", type=int, nargs="+", default=[0, 1, 2, 4, 8, 16, 32])
    _expert_args(d)
    h = esub.add_parser(
        "hidden-state", help="near-identical problems answered differently (offline)"
    )
    h.add_argument("--case-base", default=None)
    h.add_argument(
        "--answers", nargs="+", default=None, help="campaign folders: their experts' answers"
    )
    h.add_argument("--bound", type=float, default=0.95)
    h.add_argument("--limit", type=int, default=50)
    h.add_argument("--sample", type=int, default=None, help="query N cases drawn at random")
    h.add_argument("--seed", type=int, default=0)
    h.add_argument("-o", "--output", required=True)
    g = esub.add_parser("merge", help="join the shards of a campaign into one report")
    g.add_argument("campaigns", nargs="+")
    g.add_argument("-o", "--output", required=True)
    r = esub.add_parser("report", help="make a campaign's report again from its folder")
    r.add_argument("campaign")
    k = esub.add_parser(
        "compare",
        help="campaigns of several experts side by side (the depth curve, one per expert)",
    )
    k.add_argument("campaigns", nargs="+")
    k.add_argument(
        "--label",
        action="append",
        default=[],
        help="a name per campaign, in order (default: its expert)",
    )
    k.add_argument("-o", "--output", required=True)


# ------------------------------------------------------------------------------ campaigns


def design_of(args) -> dict:
    """The options that decide a campaign's trials."""
    design = {
        "experiment": args.experiment,
        "seed": args.seed,
        "case_base": str(Path(args.case_base).resolve()),
    }
    if args.experiment == "mining":
        design["secondary"] = str(Path(args.secondary).resolve())
    for key in DESIGN[args.experiment]:
        value = getattr(args, key)
        design[key] = list(value) if isinstance(value, (list, tuple)) else value
    return design


def _fingerprint(cb) -> dict:
    cases = [c for e in cb.episodes for c in e.cases]
    return {
        "cases": len(cases),
        "first": cases[0].key if cases else None,
        "last": cases[-1].key if cases else None,
    }


def make_trials(design: dict, cb, secondary=None):
    """The trials of a design, each sequence with the design's timing."""
    import attrs

    trials = _design_trials(design, cb, secondary)
    timing = design.get("timing", "follow")
    if timing == "follow":
        return trials
    return [
        attrs.evolve(
            t,
            sequence=attrs.evolve(
                t.sequence, header=attrs.evolve(t.sequence.header, timing=timing)
            ),
        )
        for t in trials
    ]


def _design_trials(design: dict, cb, secondary=None):
    from sequences import experiments as X

    exp = design["experiment"]
    if exp == "ordering":
        return X.ordering_trials(
            cb,
            design["runs"],
            design["seed"],
            design["max_cases"],
            tuple(design["stretch"]) if design.get("stretch") else None,
        )
    if exp == "connecting":
        return X.connecting_trials(
            cb,
            design["runs"],
            design["per_run"],
            design["seed"],
            design["alpha"],
            design["window"],
            tuple(design["remove"]),
            design["score"],
            design.get("mode", "absolute"),
            connector_for(design.get("method", "stimulus"), cb),
        )
    if exp == "mining":
        return X.mining_trials(
            cb,
            secondary,
            design["rare"],
            design["alpha"],
            design["context"],
            design["seed"],
            design["limit"],
            connector=connector_for(design.get("method", "stimulus"), cb),
        )
    if exp == "depth":
        return X.depth_trials(
            cb, design["targets"], design["depths"], design["seed"], design["runs"]
        )
    raise ValueError(f"unknown experiment {exp!r}")


def _saved(folder: Path) -> dict | None:
    """A campaign folder's ``campaign.json``, None when there is none."""
    state = Path(folder) / "campaign.json"
    return read_json_file(state) if state.exists() else None


def _parts(folder: Path, saved: dict) -> list[Path]:
    """The folders holding a campaign's case logs: its own, or a merge's shards."""
    return [Path(f) for f in saved.get("merged", [folder])]


def _logs(folder: Path):
    """A campaign's case logs, as the outcomes scoring needs."""
    from sequences.caselog import read_caselog

    return [
        read_caselog(p, outcomes=True) for p in sorted((folder / "cases").glob("attempt-*.jsonl"))
    ]


def _headers(folder: Path) -> dict:
    from sequences.seqfile import read_headers

    out = {h.id: h for h in read_headers(folder / "sequences.jsonl")}
    return out


def score_campaigns(folders: list[Path], answers_out: list | None = None) -> tuple[dict, dict]:
    """The scores of one campaign, or of the shards of one, and how many presentations did
    not finish (``answers_out``: filled with the scored answers)."""
    from sequences.experiments import answers_from_caselog, score

    headers: dict = {}
    logs = []
    for f in folders:
        headers.update(_headers(f))
        logs += _logs(f)
    answers, unfinished = answers_from_caselog(logs, headers)
    if answers_out is not None:
        answers_out.extend(answers)
    rare = None
    for f in folders:
        rare = _saved(f)["design"].get("rare", rare)
    scored = {a.trial for a in answers}
    missing = sorted(set(headers) - scored)
    return score(answers, rare), {
        "unanswered": missing,
        "incomplete_presentations": sum(unfinished.values()),
    }


def run_campaign(
    design: dict,
    cb,
    folder: Path,
    expert: dict,
    *,
    secondary=None,
    shard: tuple[int, int] | None = None,
    resume: bool = False,
    progress: bool = True,
    out=None,
) -> dict:
    """Design (or, resuming, read) the trials, present what no case log holds whole, score,
    write the report; the report's data."""
    out = sys.stdout if out is None else out
    from expert_adapters.adapter import spec_from
    from sequences.experiments import answered_ids
    from sequences.experiments import shard as take_shard
    from sequences.seqfile import read_sequences, write_sequences

    from .experiment_report import write_report
    from .presenting import Presenter

    folder = Path(folder)
    state = folder / "campaign.json"
    if state.exists() and not resume:
        raise ValueError(f"{folder} holds a campaign already: --resume to go on, or another folder")
    if resume and state.exists():
        saved = _saved(folder)
        if saved["design"] != design or saved.get("shard") != (list(shard) if shard else None):
            diff = [
                k for k in {*design, *saved["design"]} if design.get(k) != saved["design"].get(k)
            ]
            if saved.get("shard") != (list(shard) if shard else None):
                diff.append("shard")
            raise ValueError(
                f"--resume with other design options than {state}: {', '.join(sorted(diff))}"
            )
        if saved.get("fingerprint") != _fingerprint(cb):
            raise ValueError(f"the case base is not the one {state} was designed on")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "cases").mkdir(exist_ok=True)
    seq_file = folder / "sequences.jsonl"
    if not (resume and seq_file.exists() and state.exists()):
        trials = make_trials(design, cb, secondary)
        if shard is not None:
            trials = take_shard(trials, *shard)
        write_sequences(seq_file, [t.sequence for t in trials])
        write_output(
            state,
            json.dumps(
                {
                    "design": design,
                    "shard": list(shard) if shard else None,
                    "fingerprint": _fingerprint(cb),
                    "expert": _public(expert),
                    "trials": len(trials),
                    "created": time.time(),
                },
                indent=1,
            )
            + "\n",
        )
    attempts = sorted((folder / "cases").glob("attempt-*.jsonl"))
    done = answered_ids(_logs(folder)) if attempts else set()
    todo = seq_file
    if done:
        pending = [s for s in read_sequences(seq_file, compact=True) if s.id not in done]
        todo = folder / "presented" / f"pending-{len(attempts) + 1}.jsonl"
        todo.parent.mkdir(exist_ok=True)
        write_sequences(todo, pending)
        print(f"resuming: {len(done)} trials answered, {len(pending)} to present", file=out)
    else:
        pending = None
    presentation = _previous_presentation(folder)
    if pending is None or pending:
        n = len(attempts) + 1
        log = folder / "cases" / f"attempt-{n}.jsonl"
        spec = spec_from(
            expert["expert"], expert.get("expert_dir"), expert.get("cwd"), expert.get("env") or {}
        )
        with (
            _bar(progress, out) as bar,
            Presenter(
                spec,
                expert.get("players", 1),
                log,
                folder / "logs" / f"attempt-{n}",
                team=expert.get("team", "Expert"),
                clock=expert.get("clock", "synch"),
                time_scale=expert.get("time_scale", 1.0),
                rcss=expert.get("rcss"),
                goalie_first=expert.get("goalie_first", False),
                restart_between=expert.get("restart_between", False),
                as_observed=expert.get("as_observed", False),
            ) as presenter,
        ):
            result = presenter.present(
                todo, bar, expert.get("timeout", 86400.0), folder / "presented"
            )
        presentation = _add_presentation(folder, presentation, result, expert)
    answers: list = []
    scores, missing = score_campaigns([folder], answers)
    meta = {**design, **_public(expert), "shards": f"{shard[0]}/{shard[1]}" if shard else None}
    presentation = {**presentation, **missing}
    misses = miss_pictures(folder, answers)
    write_report(folder, scores, meta, presentation, misses=misses)
    return {"scores": scores, "presentation": presentation, "meta": meta}


def _sequences_by_id(path: Path, ids: set[str]) -> list:
    """The sequences of ``path`` with these ids, reading only their lines."""
    from sequences.seqfile import read_sequence_text

    keep, take = [], False
    with Path(path).open(encoding="utf-8") as fh:
        for line in fh:
            if line.startswith('{"kind":"sequence"'):
                take = any(f'"id":{json.dumps(i)}' in line for i in ids)
            if take:
                keep.append(line)
    return read_sequence_text("".join(keep), str(path)) if keep else []


def miss_pictures(folder: Path, answers: list, limit: int = 6) -> list[dict]:
    """Pictures (``fakeserver plot``) of the first ``limit`` trials whose target was
    answered otherwise than known, in ``plots/misses/``: what the expert was shown."""
    from .plot import plot_problem, plot_sequence

    wrong = [a for a in answers if a.known != a.answered]
    chosen, seen = [], set()
    for a in wrong:
        if a.trial not in seen:
            seen.add(a.trial)
            chosen.append(a)
        if len(chosen) >= limit:
            break
    if not chosen:
        return []
    out_dir = folder / "plots" / "misses"
    out_dir.mkdir(parents=True, exist_ok=True)
    by_id = {
        s.id: s for s in _sequences_by_id(folder / "sequences.jsonl", {a.trial for a in chosen})
    }
    made = []
    for n, a in enumerate(chosen, 1):
        seq = by_id.get(a.trial)
        if seq is None:
            continue
        path = out_dir / f"miss-{n}.png"
        if len(seq) > 60:  # a whole episode: the problem alone
            plot_problem(path, seq.problems[a.step], seq.header.team, f"{a.trial} step {a.step}:")
        else:
            plot_sequence(path, seq, seq.header.team)
        made.append(
            {
                "trial": a.trial,
                "step": a.step,
                "known": a.known,
                "answered": a.answered,
                "picture": str(path.relative_to(folder)),
            }
        )
    return made


def _public(expert: dict) -> dict:
    return {
        k: v
        for k, v in expert.items()
        if k in ("expert", "players", "clock", "time_scale", "restart_between", "as_observed")
    }


def _previous_presentation(folder: Path) -> dict:
    path = folder / "presentation.json"
    if path.exists():
        return read_json_file(path)
    return {
        "sequences": 0,
        "problems": 0,
        "seconds": 0.0,
        "restarts": 0,
        "represented": 0,
        "unfinished": [],
        "attempts": [],
    }


def _add_presentation(folder: Path, prev: dict, result, expert: dict) -> dict:
    agg = {
        "sequences": prev["sequences"] + result.sequences,
        "problems": prev["problems"] + result.problems,
        "seconds": prev["seconds"] + result.seconds,
        "restarts": prev["restarts"] + result.restarts,
        "represented": prev["represented"] + result.represented,
        "cycles": prev.get("cycles", 0) + result.cycles,
        "unfinished": list(result.unfinished),
        "attempts": [
            *prev.get("attempts", []),
            {
                "clock": expert.get("clock", "synch"),
                "players": expert.get("players", 1),
                "problems": result.problems,
                "cycles": result.cycles,
                "seconds": round(result.seconds, 3),
            },
        ],
    }
    agg["rate"] = agg["problems"] / agg["seconds"] if agg["seconds"] > 0 else 0.0
    write_output((folder / "presentation.json"), json.dumps(agg, indent=1) + "\n")
    return agg


class _bar:
    """A rich progress bar on a terminal (problems answered, rate, time left); nothing
    otherwise. Called as ``bar(done, total)``."""

    def __init__(self, show: bool, out) -> None:
        self.show = show and getattr(out, "isatty", lambda: False)()
        self._p = None
        self._task = None

    def __enter__(self):
        if self.show:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._p = Progress(
                TextColumn("problems answered"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[rate]}"),
                TimeElapsedColumn(),
                TextColumn("left"),
                TimeRemainingColumn(),
            )
            self._p.__enter__()
            self._task = self._p.add_task("problems", total=None, rate="")
            self._t0 = time.monotonic()
        return self

    def __call__(self, done: int, total: int) -> None:
        if self._p is not None:
            dt = time.monotonic() - self._t0
            rate = f"{done / dt:,.0f}/s" if dt > 0 else ""
            self._p.update(self._task, completed=done, total=total, rate=rate)

    def __exit__(self, *exc) -> None:
        if self._p is not None:
            self._p.__exit__(*exc)


# ------------------------------------------------------------------------------- commands


def _team_default(cb, as_observed: bool) -> str:
    """The observed team's name when the experts play the observed players (the scenes name
    their teammates by it), else ``Expert``."""
    if as_observed:
        team = next((e.team for e in cb.episodes if e.team), None)
        if team:
            return team
    return "Expert"


def _print_summary(data: dict, folder: Path, out=None) -> None:
    out = sys.stdout if out is None else out
    from .experiment_report import table1_lines

    print("\n".join(table1_lines(data["scores"])), file=out)
    p = data.get("presentation") or {}
    if p.get("problems"):
        print(
            f"{p['problems']} problems presented in {p['seconds']:.1f} s ({p.get('rate', 0):.0f}/s); "
            f"restarts {p['restarts']}, presented again {p['represented']}, unanswered {len(p.get('unanswered', []))}",
            file=out,
        )
    print(f"report: {folder / 'report.md'} (plots in {folder / 'plots'})", file=out)


def _merge(args) -> int:
    from .experiment_report import write_report

    folders = [Path(c) for c in args.campaigns]
    designs, shards = [], []
    for f in folders:
        saved = _saved(f)
        if saved is None:
            return _fail(f"{f} is not a campaign folder (no campaign.json)")
        designs.append(saved["design"])
        shards.append(tuple(saved["shard"]) if saved.get("shard") else None)
    if any(d != designs[0] for d in designs):
        return _fail(
            "the campaigns were designed with different options; only shards of one campaign merge"
        )
    if None in shards:
        return _fail("only shards (--shard K/N) merge")
    n = shards[0][1]
    if any(s[1] != n for s in shards) or len(set(shards)) != len(shards):
        return _fail(
            f"shards must be distinct parts of one split: got {', '.join(f'{k}/{m}' for k, m in shards)}"
        )
    missing = sorted(set(range(1, n + 1)) - {k for k, _n in shards})
    scores, rest = score_campaigns(folders)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    pres = [_previous_presentation(f) for f in folders]
    presentation = {
        k: sum(p[k] for p in pres)
        for k in ("sequences", "problems", "seconds", "restarts", "represented")
    }
    presentation["rate"] = (
        presentation["problems"] / presentation["seconds"] if presentation["seconds"] else 0.0
    )
    presentation.update(rest, unfinished=[u for p in pres for u in p.get("unfinished", [])])
    meta = {
        **designs[0],
        "shards": f"{len(shards)} of {n} merged" + (f" (missing {missing})" if missing else ""),
    }
    write_output(
        out / "campaign.json",
        json.dumps(
            {
                "design": designs[0],
                "merged": [str(f.resolve()) for f in folders],
                "shards": [list(s) for s in shards],
            },
            indent=1,
        )
        + "\n"
    )
    write_report(out, scores, meta, presentation)
    _print_summary({"scores": scores, "presentation": presentation}, out)
    if missing:
        print(f"fakeserver experiment merge: shards {missing} of {n} are missing", file=sys.stderr)
        return 1
    return 0


def _report(args) -> int:
    from .experiment_report import write_report

    folder = Path(args.campaign)
    saved = _saved(folder)
    if saved is None:
        return _fail(f"{folder} is not a campaign folder (no campaign.json)")
    folders = _parts(folder, saved)
    answers: list = []
    scores, rest = score_campaigns(folders, answers)
    pres = {**_previous_presentation(folder), **rest}
    misses = miss_pictures(folder, answers) if len(folders) == 1 and folders[0] == folder else []
    write_report(
        folder, scores, {**saved["design"], **saved.get("expert", {})}, pres, misses=misses
    )
    _print_summary({"scores": scores, "presentation": pres}, folder)
    return 0


def _compare(args) -> int:
    """Each campaign's figures side by side, one column per campaign; the depth curves in
    one plot."""
    from .experiment_report import label, ordered_keys
    from .plots import depth_plot

    folders = [Path(c) for c in args.campaigns]
    if args.label and len(args.label) != len(folders):
        return _fail("give one --label per campaign, or none")
    names, all_scores = [], []
    for n, f in enumerate(folders):
        saved = _saved(f)
        if saved is None:
            return _fail(f"{f} is not a campaign folder (no campaign.json)")
        scores, _rest = score_campaigns(_parts(f, saved))
        names.append(args.label[n] if args.label else saved.get("expert", {}).get("expert", f.name))
        all_scores.append(scores)
    out = Path(args.output)
    (out / "plots").mkdir(parents=True, exist_ok=True)
    keys = ordered_keys({k: None for s in all_scores for k in s})
    lines = [
        "# Experts side by side",
        "",
        "Global F over dash, turn and kick (95% CI over runs).",
        "",
        "| condition | " + " | ".join(names) + " |",
        "|" + " --- |" * (len(names) + 1),
    ]
    for k in keys:
        cells = []
        for s in all_scores:
            m = s.get(k, {}).get("paper_f")
            cells.append(
                "-"
                if not m or m["mean"] is None
                else (
                    f"{m['mean']:.3f}"
                    + (f" [{m['low']:.3f}, {m['high']:.3f}]" if m["low"] is not None else "")
                )
            )
        lines.append(f"| {label(k)} | " + " | ".join(cells) + " |")
    curves = []
    for name, s in zip(names, all_scores, strict=True):
        pts = sorted(
            (int(k.split("/d")[1]), v["paper_f"]["mean"], v["paper_f"]["low"], v["paper_f"]["high"])
            for k, v in s.items()
            if k.startswith("depth/")
        )
        if pts:
            curves.append((name, pts))
    if curves:
        depth_plot(out / "plots" / "depth.png", curves)
        lines += [
            "",
            "![global F against the context before the target, one curve per expert](plots/depth.png)",
        ]
    write_output((out / "compare.md"), "\n".join(lines) + "\n")
    print("\n".join(lines[4:]))
    print(f"comparison: {out / 'compare.md'}")
    return 0


def _hidden(args) -> int:
    from sequences.experiments import answers_case_base, hidden_state

    from .common import load_casebase
    from .experiment_report import write_report

    if (args.case_base is None) == (args.answers is None):
        return _fail("give --case-base CB or --answers CAMPAIGN...")
    if not 0.0 < args.bound <= 1.0:
        return _fail("--bound is a similarity in (0, 1]")
    if args.case_base is not None:
        cb = load_casebase(args.case_base)
        if cb is None:
            return 1
        source = args.case_base
    else:
        logs = []
        for f in args.answers:
            if not (Path(f) / "cases").is_dir():
                return _fail(f"{f} is not a campaign folder (no cases/)")
            from sequences.caselog import read_caselog

            logs += [read_caselog(p) for p in sorted((Path(f) / "cases").glob("attempt-*.jsonl"))]
        cb = answers_case_base(logs)
        source = ", ".join(args.answers)
    pairs = hidden_state(cb, args.bound, args.limit, args.sample, args.seed)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    listed = [_pair_json(cb, p) for p in pairs]
    meta = {
        "experiment": "hidden-state",
        "case_base": source,
        "bound": args.bound,
        "sample": args.sample,
        "seed": args.seed,
    }
    write_output((out / "campaign.json"), json.dumps({"design": meta}, indent=1) + "\n")
    write_report(out, {}, meta, None, listed)
    print(
        f"{len(pairs)} pairs above {args.bound:g} answered differently; report: {out / 'report.md'}"
    )
    for n, h in enumerate(listed[:10], 1):
        print(
            f"{n:3d}. {h['similarity']:.3f}  {h['a']['key']} {h['a']['action']:6s} / {h['b']['key']} {h['b']['action']}"
        )
    return 0


def _scene_text(scene) -> str:
    if scene.objects is None:
        return "(no see)"
    parts = []
    for o in scene.objects:
        if o.kind in ("line",):
            continue
        name = o.kind + ("" if not o.marker else " " + " ".join(map(str, o.marker)))
        parts.append(f"{name} {o.dist if o.dist is not None else '?'} m {o.dir:g} deg")
    return "; ".join(parts[:12]) + (f" (+{len(parts) - 12} more)" if len(parts) > 12 else "")


def _pair_json(cb, p) -> dict:
    def side(c):
        before = cb.episode(c.episode).predecessors(c.index, 3)
        return {
            "key": c.key,
            "time": c.time,
            "action": " ".join([c.action.name, *(f"{a:g}" for a in c.action.args)]),
            "before": ", ".join(b.action.name for b in before),
            "scene": _scene_text(c.scene),
        }

    return {"similarity": p.similarity, "a": side(p.a), "b": side(p.b)}


def main(args, rcss_words: list[str]) -> int:
    from sequences.experiments import parse_shard

    from .common import load_casebase

    if args.experiment == "merge":
        return _merge(args)
    if args.experiment == "report":
        return _report(args)
    if args.experiment == "compare":
        return _compare(args)
    if args.experiment == "hidden-state":
        return _hidden(args)
    if not 1 <= args.players <= 22:
        return _fail("--players must be 1..22")
    try:
        env = parse_env(args.env)
    except ValueError as exc:
        return _fail(str(exc))
    try:
        shard = parse_shard(args.shard) if args.shard else None
    except ValueError as exc:
        return _fail(f"--shard: {exc}")
    for key in ("runs", "per_run", "targets", "window"):
        if getattr(args, key, 1) < 1:
            return _fail(f"--{key.replace('_', '-')} must be at least 1")
    alpha = getattr(args, "alpha", None)  # connecting and mining have one
    if alpha is not None and not 0.0 < alpha <= 1.0:
        return _fail("--alpha is a share of each attribute's range, in (0, 1]")
    cb = load_casebase(args.case_base)
    if cb is None:
        return 1
    secondary = None
    if args.experiment == "mining":
        secondary = load_casebase(args.secondary)
        if secondary is None:
            return 1
    expert = {
        "expert": args.expert,
        "expert_dir": args.expert_dir,
        "cwd": args.cwd,
        "env": env,
        "players": args.players,
        "team": args.team or _team_default(cb, args.as_observed),
        "goalie_first": args.goalie_first,
        "clock": args.clock,
        "time_scale": args.time_scale,
        "rcss": rcss_words,
        "restart_between": args.restart_between,
        "as_observed": args.as_observed,
        "timeout": args.timeout,
    }
    from .run import _sigterm_as_interrupt

    folder = Path(args.output)
    try:
        with _sigterm_as_interrupt():
            data = run_campaign(
                design_of(args),
                cb,
                folder,
                expert,
                secondary=secondary,
                shard=shard,
                resume=args.resume,
            )
    except (RuntimeError, ValueError) as exc:
        return _fail(str(exc), 1)
    except KeyboardInterrupt:
        print(f"fakeserver experiment: stopped; --resume -o {folder} goes on", file=sys.stderr)
        return 130
    _print_summary(data, folder)
    return 0
