"""A campaign folder: the design of its trials, its state, presenting it through the
engine, scoring its case logs (``docs/experiments.md``).

    campaign.json          the design (experiment, seed, sizes, case base) and the shard
    sequences.jsonl        every trial of this shard (its header names experiment, condition, run)
    compiled/part-K.compiled  the same trials compiled for the wire, a file a connecting run
                           (or the design), each presented as soon as it is made
    cases/attempt-N.jsonl  the case log of each presentation (``--resume`` adds one; with
                           several daemons, attempt-N.dK.jsonl beside it from the K-th)
    presented/             sequences presented again after an expert exited
    logs/attempt-N/        the daemon's and the experts' logs
    report.md, report.json, plots/*.png

A campaign is designed once (seeded: the same options give the same trials) and presented
until every trial was answered whole; ``--resume`` presents only the trials no case log holds
whole.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from sequences.cases.storage import write_output
from sequences.cases.textfiles import read_json_file

from ..bridge.connecting import connector_for
from .daemons import Engines
from .engine import COMPILED_SUFFIX, ExpertSettings, ProgressBar

__all__ = [
    "RUN_EXPERIMENTS",
    "DESIGN",
    "design_of",
    "make_trials",
    "run_campaign",
    "score_campaigns",
    "saved_state",
    "campaign_parts",
    "previous_presentation",
]

RUN_EXPERIMENTS = ("ordering", "connecting", "mining", "depth")

#: the trials compiled for the wire, a file a unit of the design (a connecting run), made
#: and presented while the next are designed (``fakeserver.core.compiled``)
COMPILED_DIR = "compiled"
#: the trials compiled for the wire in one file, as campaigns before wrote them
COMPILED_NAME = "sequences.compiled"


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
        "control",
        "ablate",
        "ablate_from",
        "last_see",
        "loop_target",
        "loop_pull",
    ),
    "mining": ("rare", "alpha", "context", "limit", "method", "timing", "last_see", "loop_target", "loop_pull", "as_faced", "own_history"),
    "depth": ("runs", "targets", "depths", "timing"),
}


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
    full = [e for e in cb.episodes if len(e.cases)]
    return {
        "cases": len(cb),
        "first": full[0].cases[0].key if full else None,
        "last": full[-1].cases[-1].key if full else None,
    }


def make_trials(design: dict, cb, secondary=None):
    """The trials of a design, each sequence with the design's timing."""
    return [t for unit in trial_units(design, cb, secondary) for t in unit]


def trial_units(design: dict, cb, secondary=None) -> Iterator[list]:
    """The trials of a design in the units they are made in, each sequence with the
    design's timing: a connecting run at a time (the same trials, in the same order, as
    :func:`make_trials`), the other experiments' all at once. The design is checked before
    this returns; each unit is made as it is asked for."""
    import attrs

    units = _design_units(design, cb, secondary)
    timing = design.get("timing", "follow")
    if timing == "follow":
        return units

    def timed(t):
        header = attrs.evolve(t.sequence.header, timing=timing)
        return attrs.evolve(t, sequence=attrs.evolve(t.sequence, header=header))

    return ([timed(t) for t in unit] for unit in units)


def _design_units(design: dict, cb, secondary=None) -> Iterator[list]:
    from sequences.experiments import designs as X

    exp = design["experiment"]
    if exp == "ordering":
        return iter([X.ordering_trials(
            cb,
            design["runs"],
            design["seed"],
            design["max_cases"],
            tuple(design["stretch"]) if design.get("stretch") else None,
        )])
    if exp == "connecting":
        return X.connecting_runs(
            cb,
            design["runs"],
            design["per_run"],
            design["seed"],
            design["alpha"],
            design["window"],
            tuple(design["remove"]),
            design["score"],
            design.get("mode", "absolute"),
            connector_for(design.get("method", "stimulus"), cb, design.get("loop_target"), design.get("loop_pull")),
            control=bool(design.get("control", False)),
            ablate=tuple(design.get("ablate") or ()),
            ablate_from=design.get("ablate_from") or "jump",
            last_see=bool(design.get("last_see")),
        )
    if exp == "mining":
        return iter([X.mining_trials(
            cb,
            secondary,
            design["rare"],
            design["alpha"],
            design["context"],
            design["seed"],
            design["limit"],
            connector=connector_for(design.get("method", "stimulus"), cb, design.get("loop_target"), design.get("loop_pull")),
            last_see=bool(design.get("last_see")),
            as_faced=bool(design.get("as_faced")),
            own_history=bool(design.get("own_history")),
        )])
    if exp == "depth":
        return iter([X.depth_trials(
            cb, design["targets"], design["depths"], design["seed"], design["runs"]
        )])
    raise ValueError(f"unknown experiment {exp!r}")


def saved_state(folder: Path) -> dict | None:
    """A campaign folder's ``campaign.json``, None when there is none."""
    state = Path(folder) / "campaign.json"
    return read_json_file(state) if state.exists() else None


def campaign_parts(folder: Path, saved: dict) -> list[Path]:
    """The folders holding a campaign's case logs: its own, or a merge's shards."""
    return [Path(f) for f in saved.get("merged", [folder])]


def campaign_logs(folder: Path):
    """A campaign's case logs, as the outcomes scoring needs."""
    from sequences.cases.caselog import read_caselog

    return [
        read_caselog(p, outcomes=True) for p in sorted((folder / "cases").glob("attempt-*.jsonl"))
    ]


def _headers(folder: Path) -> dict:
    from sequences.cases.seqfile import read_headers

    out = {h.id: h for h in read_headers(folder / "sequences.jsonl")}
    return out


def score_campaigns(folders: list[Path], answers_out: list | None = None) -> tuple[dict, dict]:
    """The scores of one campaign, or of the shards of one, and how many presentations did
    not finish (``answers_out``: filled with the scored answers)."""
    from sequences.experiments.designs import answers_from_caselog, score
    from sequences.experiments.scoring import by_group

    headers: dict = {}
    logs = []
    for f in folders:
        headers.update(_headers(f))
        logs += campaign_logs(f)
    answers, unfinished = answers_from_caselog(logs, headers)
    if answers_out is not None:
        answers_out.extend(answers)
    designs = [saved_state(f)["design"] for f in folders]  # the shards of one design
    rare = next((d["rare"] for d in reversed(designs) if "rare" in d), None)
    scored = {a.trial for a in answers}
    missing = sorted(set(headers) - scored)
    scores = score(answers, rare)
    if "ordering/random" in scores:
        from sequences.experiments.agreement import order_agreement

        scores["ordering/random"]["order_agreement"] = order_agreement(answers, headers)
    conditions = {k.split("/", 1)[1]: v for k, v in scores.items() if k.startswith("connecting/")}
    if {"with", "without", "whole"} <= set(conditions):
        from sequences.experiments.recovery import recovered

        # each condition's global F per run, both ways
        per_run = {
            f: {c: {r: v[f] for r, v in s["runs"].items()} for c, s in conditions.items()}
            for f in ("paper_f", "all_f")
        }
        scores["connecting/with"]["recovered"] = {
            f: recovered(pr["with"], pr["without"], pr["whole"]) for f, pr in per_run.items()
        }
        groups = by_group(answers)
        if groups:
            scores["connecting/with"]["by_target"] = groups
        _ablation(scores, per_run, designs[0])
    return scores, {
        "unanswered": missing,
        "incomplete_presentations": sum(unfinished.values()),
    }


def _ablation(scores: dict, per_run: dict, design: dict) -> None:
    """What each component of the gap taken from the jump (or the connector) costs the whole
    window (:func:`sequences.experiments.ablation.ablation_rows`, from each connecting condition's global F
    per run), under the control's scores."""
    from sequences.experiments.ablation import ablation_rows

    if not any(c.startswith("ablate-") for c in per_run["paper_f"]):
        return
    source = design.get("ablate_from") or "jump"
    scores["connecting/whole"]["ablation"] = {
        "from": "the jump" if source == "jump" else f"the connector ({design.get('method', 'stimulus')})",
        **{f: ablation_rows(pr) for f, pr in per_run.items()},
    }


def run_campaign(
    design: dict,
    cb,
    folder: Path,
    expert: ExpertSettings,
    *,
    secondary=None,
    shard: tuple[int, int] | None = None,
    resume: bool = False,
    progress: bool = True,
    out=None,
    miss_plots: int = 0,
) -> dict:
    """Design (or, resuming, read) the trials, present what no case log holds whole, score,
    write the report (with pictures of the first ``miss_plots`` misses); the report's data."""
    out = sys.stdout if out is None else out
    from sequences.cases.seqfile import read_sequences, write_sequences
    from sequences.experiments.designs import answered_ids

    from .campaign_misses import miss_pictures
    from .experiment_report import write_report

    folder = Path(folder)
    _check_resume(folder, design, cb, shard, resume)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "cases").mkdir(exist_ok=True)
    seq_file = folder / "sequences.jsonl"
    designer = None
    if not (resume and seq_file.exists() and _designed(folder)):
        # the first unit designed here (what is wrong with the design said before anything
        # starts), the rest while the first are presented
        designer = _design_campaign(folder, design, cb, secondary, shard, expert)
    try:
        # (each presentation's first daemon's log: the others' are attempt-N.dK.jsonl beside it)
        attempts = sorted(p for p in (folder / "cases").glob("attempt-*.jsonl") if ".d" not in p.stem)
        done = answered_ids(campaign_logs(folder)) if attempts else set()
        if done:
            if designer is not None:  # (a design that had not finished: made again whole)
                designer.wait()
            pending = [s for s in read_sequences(seq_file, compact=True) if s.id not in done]
            todo = folder / "presented" / f"pending-{len(attempts) + 1}.jsonl"
            todo.parent.mkdir(exist_ok=True)
            write_sequences(todo, pending)
            print(f"resuming: {len(done)} trials answered, {len(pending)} to present", file=out)
        else:
            pending = None
            todo = designer.parts if designer is not None else _compiled_trials(folder)
        presentation = previous_presentation(folder)
        if pending is None or pending:
            n = len(attempts) + 1
            log = folder / "cases" / f"attempt-{n}.jsonl"
            compiled = not isinstance(todo, Path) or todo.suffix == COMPILED_SUFFIX
            with (
                ProgressBar(progress, out) as bar,
                Engines(expert, log, folder / "logs" / f"attempt-{n}", out,
                        folder / "game-logs" / f"attempt-{n}", compiled=compiled) as engine,  # fmt: skip
            ):
                result = engine.present(todo, bar, folder / "presented")
            presentation = _add_presentation(folder, presentation, result, expert)
        if designer is not None:
            designer.wait()  # sequences.jsonl and the state written whole
    finally:
        if designer is not None:
            designer.stop()
    answers: list = []
    scores, missing = score_campaigns([folder], answers)
    meta = {**design, **expert.public(), "shards": f"{shard[0]}/{shard[1]}" if shard else None}
    presentation = {**presentation, **missing}
    misses = miss_pictures(folder, answers, miss_plots)
    write_report(folder, scores, meta, presentation, misses=misses)
    return {"scores": scores, "presentation": presentation, "meta": meta}


def _check_resume(folder: Path, design: dict, cb, shard, resume: bool) -> None:
    """A folder that holds a campaign is gone on with only by --resume, and only with the
    design and the case base it was made with (ValueError names what differs)."""
    state = folder / "campaign.json"
    if state.exists() and not resume:
        raise ValueError(f"{folder} holds a campaign already: --resume to go on, or another folder")
    if not (resume and state.exists()):
        return
    saved = saved_state(folder)
    # an option a campaign was designed before (absent from its campaign.json) was None then
    diff = [k for k in {*design, *saved["design"]} if design.get(k) != saved["design"].get(k)]
    if saved.get("shard") != (list(shard) if shard else None):
        diff.append("shard")
    if diff:
        raise ValueError(f"--resume with other design options than {state}: {', '.join(sorted(diff))}")
    if saved.get("fingerprint") != _fingerprint(cb):
        raise ValueError(f"the case base is not the one {state} was designed on")


def _designed(folder: Path) -> bool:
    """The campaign's design was written whole (a state from before designs were written
    while presented says nothing, and was)."""
    state = saved_state(folder)
    return state is not None and state.get("designed", True)


def _compiled_trials(folder: Path):
    """What a campaign designed before presents: its trials compiled for the wire (a file
    a unit, or one file as campaigns before wrote), else its sequence file."""
    parts = sorted((folder / COMPILED_DIR).glob("part-*" + COMPILED_SUFFIX))
    if parts:
        return parts
    whole = folder / COMPILED_NAME
    return whole if whole.exists() else folder / "sequences.jsonl"


def _design_campaign(folder: Path, design: dict, cb, secondary, shard, expert: ExpertSettings) -> _Designer:
    """The trials designed and written: the first unit now, the rest on a thread
    (:class:`_Designer`); the state (campaign.json) says ``designed`` once sequences.jsonl
    is written whole."""
    from sequences.experiments.designs import shard as take_shard

    if shard is None:
        units = trial_units(design, cb, secondary)
    else:  # whole units of the run in each shard, drawn over every trial
        units = iter([take_shard(make_trials(design, cb, secondary), *shard)])
    state = {
        "design": design,
        "shard": list(shard) if shard else None,
        "fingerprint": _fingerprint(cb),
        "expert": expert.public(),
        "trials": None,
        "designed": False,
        "created": time.time(),
    }
    designer = _Designer(folder, units, state)
    designer.first()
    designer.start()
    return designer


class _Designer:
    """A campaign's trials written as they are designed, a unit at a time (a connecting
    run): each unit compiled for the wire into a file of its own (``compiled/part-K``, put
    to :attr:`parts` for the engine to present at once), every trial's lines kept for
    ``sequences.jsonl``, written whole with the state once the last unit is made. The
    first unit on the caller's thread (:meth:`first`), the rest on a thread of its own
    (:meth:`start`): the campaign presents the first runs while it designs the next."""

    def __init__(self, folder: Path, units, state: dict) -> None:
        from sequences.cases.seqfile import ProblemLines

        from .engine import Parts

        self.folder = folder
        self._units = units
        self._state = state
        self.parts = Parts()
        self._lines: list[list[str]] = []
        self._made = ProblemLines()  # a scene shown in several trials made into JSON once
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._k = 0
        parts = folder / COMPILED_DIR
        parts.mkdir(exist_ok=True)
        for old in parts.glob("part-*" + COMPILED_SUFFIX):  # a design made again replaces them
            old.unlink()
        (folder / COMPILED_NAME).unlink(missing_ok=True)
        write_output(folder / "campaign.json", json.dumps(state, indent=1) + "\n")

    def first(self) -> None:
        unit = next(self._units, None)
        if unit is not None:
            self._write(unit)
        else:
            self._finish()

    def start(self) -> None:
        if self._state["designed"]:
            return
        self._thread = threading.Thread(target=self._run, name="design", daemon=True)
        self._thread.start()

    def wait(self) -> None:
        """Until every unit is written; what went wrong in the making is raised."""
        if self._thread is not None:
            self._thread.join()
        if self._error is not None:
            raise self._error

    def stop(self) -> None:
        """No more units made (the campaign stops: presenting failed, or was interrupted)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()

    def _run(self) -> None:
        try:
            for unit in self._units:
                if self._stop.is_set():
                    raise RuntimeError("the campaign stopped before its design was made whole")
                self._write(unit)
            self._finish()
        except BaseException as exc:
            self._error = exc
            self.parts.fail(exc)

    def _write(self, trials: list) -> None:
        """A unit's trials compiled (from the objects and the lines made of them: nothing
        read back) into a part the engine is given at once."""
        from sequences.cases.seqfile import sequence_to_lines

        from ..core.compiled import compile_sequences, write_compiled

        sequences = [t.sequence for t in trials]
        lines = [list(sequence_to_lines(s, self._made)) for s in sequences]
        self._lines += lines
        if not sequences:
            return
        self._k += 1
        path = self.folder / COMPILED_DIR / f"part-{self._k:04d}{COMPILED_SUFFIX}"
        source = str(self.folder / "sequences.jsonl")
        write_compiled(path, compile_sequences([(s, ls[1:]) for s, ls in zip(sequences, lines, strict=True)], source, ()))
        self.parts.put(path)

    def _finish(self) -> None:
        from sequences.cases.seqfile import write_sequence_lines

        write_sequence_lines(self.folder / "sequences.jsonl", self._lines)
        self._state = {**self._state, "trials": len(self._lines), "designed": True}
        write_output(self.folder / "campaign.json", json.dumps(self._state, indent=1) + "\n")
        self.parts.close()


def previous_presentation(folder: Path) -> dict:
    path = folder / "presentation.json"
    if path.exists():
        got = read_json_file(path)
        if "represented" in got:  # a folder written before the name was presented_again
            got.setdefault("presented_again", got.pop("represented"))
        return got
    return {
        "sequences": 0,
        "problems": 0,
        "seconds": 0.0,
        "restarts": 0,
        "presented_again": 0,
        "unfinished": [],
        "attempts": [],
    }


def _add_presentation(folder: Path, prev: dict, result, expert: ExpertSettings) -> dict:
    agg = {
        "sequences": prev["sequences"] + result.sequences,
        "problems": prev["problems"] + result.problems,
        "seconds": prev["seconds"] + result.seconds,
        "restarts": prev["restarts"] + result.restarts,
        "silenced": prev.get("silenced", 0) + result.silenced,
        "presented_again": prev["presented_again"] + result.presented_again,
        "cycles": prev.get("cycles", 0) + result.cycles,
        "unfinished": list(result.unfinished),
        "attempts": [
            *prev.get("attempts", []),
            {
                "clock": expert.clock,
                "players": expert.players,
                "problems": result.problems,
                "cycles": result.cycles,
                "seconds": round(result.seconds, 3),
            },
        ],
    }
    agg["rate"] = agg["problems"] / agg["seconds"] if agg["seconds"] > 0 else 0.0
    write_output((folder / "presentation.json"), json.dumps(agg, indent=1) + "\n")
    return agg
