"""``fakeserver experiment learning``: the learner's curve, a first case base grown to the
same sizes by watching longer (``passive``), by the active loop (``active``) and by random
problems put to the expert (``random``), measured after each size on a held-out test set
(:mod:`sequences.active.learning`, ``docs/experiments.md``).

The campaign folder::

    campaign.json                   the design (and this part's --shard)
    baseline.json                   the first case base measured (size 0, every arm's start)
    units/ARM-sSEED/size-N/         one step of one arm and seed:
        chosen.json                 the pool's cases the step took (positions, reasons)
        problems.jsonl              (asked arms) the problems put to the expert
        sequences.jsonl, cases.jsonl, run.txt   (asked arms) what was presented, the answers
        added.jsonl                 the cases the step added
        done.json                   the step's row: the learners measured; written last
    report.json, report.md          the curves, the summary, in words
    learning-LEARNER.png, learning-paper.png, learning-kick.png   F against the cases added

``--resume`` keeps every step with its ``done.json`` and does an interrupted one again from
its start; ``--shard K/N`` runs the K-th of N disjoint parts of the (arm, seed) units, and
``experiment merge`` joins the parts' folders into one report.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from collections import Counter
from pathlib import Path

from sequences.active.learning import ARMS
from sequences.cases.storage import write_output
from sequences.cases.textfiles import read_json_file

__all__ = ["add_learning_parser", "learning_command", "learning_report", "is_learning", "merge_learning"]

KIND = "learning"


def add_learning_parser(esub, campaign_args) -> None:
    p = esub.add_parser(
        "learning",
        help="a first case base grown by watching longer and by asking the expert: the learner's curve",
    )
    p.add_argument("--case-base", required=True, help="the first case base (or traces)")
    p.add_argument(
        "--pool", nargs="+", required=True,
        help="recorded cases of the same expert lineage, not in the first case base nor the test: "
        "what the passive arm draws from and the others choose among (traces or case bases)",
    )  # fmt: skip
    p.add_argument("--test", nargs="+", required=True, help="the held-out test set (traces or case bases)")
    p.add_argument("--problems", nargs="+", default=None,
                   help="runtime problems files (fakeserver imitate --log-uncovered): the active arm asks them too "
                   "while they are less covered than the pool's")  # fmt: skip
    p.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000, 2000], help="cases added, in turn")
    p.add_argument("--seeds", type=int, default=3, help="runs of each arm (seeds 0..N-1 from --seed)")
    p.add_argument(
        "--arms", nargs="+", default=["passive", "active", "random"], choices=list(ARMS),
        help="passive, active, random; active-recorded: the active arm's problems with their recorded "
        "actions (the active arm as it would be with the answers the game gave)",
    )  # fmt: skip
    p.add_argument("--draw", choices=["random", "in-order"], default="random",
                   help="how the passive and random arms take the pool's cases")  # fmt: skip
    p.add_argument("--pool-share", type=float, default=1.0,
                   help="each seed's arms choose among this share of the pool, drawn by the seed")  # fmt: skip
    p.add_argument("--threshold", type=float, default=0.85, help="T: covered at this similarity")
    p.add_argument("--rare-below", type=float, default=0.05, help="rare: an action's share of the case base below this")
    p.add_argument("--rare-share", type=float, default=0.5, help="at most this share of a step's problems rare")
    p.add_argument("--k", type=int, default=1, help="the imitator's k (the baseline learner)")
    p.add_argument("--weighted-k", type=int, default=5,
                   help="a second learner: the k nearest voting by similarity (0: none)")  # fmt: skip
    p.add_argument("--adapt", choices=["direction", "none"], default="direction")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--context", type=int, default=0, help="real cases before each connection")
    p.add_argument("--present", choices=["connected", "own-history"], default="connected",
                   help="a pool problem connected from its nearest case (the paper's loop), or after its own "
                   "--context recorded cycles (what a pool of recorded games allows; runtime problems are "
                   "connected either way)")  # fmt: skip
    p.add_argument("--select", choices=["uncovered", "uncertain"], default="uncovered",
                   help="after the rare problems the active arm asks the least covered, or those whose "
                   "--weighted-k nearest cases agree least on the action")  # fmt: skip
    p.add_argument("--last-see", action="store_true",
                   help="a see-less problem connected to its player's last see, running on to it")  # fmt: skip
    campaign_args(p)


def _fail(msg: str, code: int = 2) -> int:
    print(f"fakeserver experiment learning: {msg}", file=sys.stderr)
    return code


def _design(args) -> dict:
    keep = ("case_base", "pool", "test", "problems", "sizes", "seeds", "seed", "arms", "draw", "pool_share", "threshold",
            "rare_below", "rare_share", "k", "weighted_k", "adapt", "alpha", "context", "present", "select", "last_see", "expert",
            "players", "clock", "as_observed", "team", "timing")  # fmt: skip
    return {"experiment": KIND, **{k: getattr(args, k, None) for k in keep}}


def _learners(design: dict) -> list:
    from sequences.active.learning import Learner

    out = [Learner(f"k{design['k']}", design["k"], design["threshold"], design["adapt"])]
    if design["weighted_k"] and design["weighted_k"] != design["k"]:
        w = design["weighted_k"]
        out.append(Learner(f"k{w} weighted", w, design["threshold"], design["adapt"]))
    return out


def _check(args) -> str | None:
    from sequences.active.learning import steps_of

    try:
        steps_of(args.sizes)
    except ValueError as exc:
        return f"--sizes: {exc}"
    if args.seeds < 1:
        return "--seeds must be at least 1"
    if "active-recorded" in args.arms and "active" not in args.arms:
        return "--arms: active-recorded takes the active arm's problems: name active too"
    if not 0.0 < args.pool_share <= 1.0:
        return "--pool-share is a share of the pool, in (0, 1]"
    if not 0.0 <= args.rare_share <= 1.0:
        return "--rare-share is in [0, 1]"
    if args.k < 1 or args.weighted_k < 0:
        return "--k is at least 1 and --weighted-k at least 0"
    if not 0.0 < args.alpha <= 1.0:
        return "--alpha is a share of each attribute's range, in (0, 1]"
    if args.context < 0:
        return "--context must be 0 or more"
    return None


def learning_command(args, rcss_words: list[str]) -> int:
    from sequences.experiments.shards import parse_shard

    from .engine import settings_from_args
    from .processes import sigterm_as_interrupt

    bad = _check(args)
    if bad:
        return _fail(bad)
    try:
        shard = parse_shard(args.shard) if args.shard else None
    except ValueError as exc:
        return _fail(f"--shard: {exc}")
    try:
        settings = settings_from_args(args, rcss_words)
    except ValueError as exc:
        return _fail(str(exc))
    camp = Path(args.output)
    state = camp / "campaign.json"
    design = _design(args)
    if state.exists() and not args.resume:
        return _fail(f"{camp} holds a campaign already: --resume to go on, or another folder")
    if state.exists():
        saved = read_json_file(state)
        if not _extends(saved.get("design") or {}, design):
            return _fail(f"{camp} was designed with other options: the same options (or more --seeds "
                         "and --arms) to --resume it, or another folder")  # fmt: skip
    inputs = _inputs(args)
    if isinstance(inputs, int):
        return inputs
    camp.mkdir(parents=True, exist_ok=True)
    if not state.exists() or read_json_file(state).get("design") != design:  # new, or extended
        write_output(state, json.dumps({"design": design, "shard": list(shard) if shard else None,
                                        "started": time.time()}, indent=1) + "\n")  # fmt: skip
    try:
        with sigterm_as_interrupt():
            _run(camp, design, inputs, settings, shard)
    except KeyboardInterrupt:
        print(f"fakeserver experiment learning: stopped; --resume -o {camp} goes on", file=sys.stderr)
        return 130
    except (RuntimeError, ValueError) as exc:
        return _fail(str(exc), 1)
    data = learning_report(camp)
    s = data["summary"]
    if "active_minus_passive" in s:
        print(f"at {s['size']} cases added: global F active minus passive {s['active_minus_passive']:+.3f} "
              f"(intervals apart: {s['intervals_apart']})")  # fmt: skip
    print(f"wrote {camp / 'report.md'}")
    return 0


def _inputs(args):
    """(first case base, pool, test) or the exit code once the error is said."""
    from .imitate import load_case_bases

    first = load_case_bases([args.case_base])
    if first is None:
        return 1
    if not first.cases:
        return _fail("--case-base holds no case")
    pool = load_case_bases(args.pool)
    test = load_case_bases(args.test)
    if pool is None or test is None:
        return 1
    if not pool.cases:
        return _fail("--pool holds no case")
    if not test.cases:
        return _fail("--test holds no case")
    from sequences.active.mining import read_problems
    from sequences.cases.seqfile import SequenceFileError

    try:
        runtime = [p for path in args.problems or () for p in read_problems(path)]
    except SequenceFileError as exc:
        return _fail(str(exc))
    return first, pool, test, runtime


def _played(cases) -> int:
    """How many of an episode's cases come before its game ended (time_over)."""
    return next((i for i, c in enumerate(cases) if c.play_mode == "time_over"), len(cases))


class _Pool:
    """What the arms choose among, by position: the pool's cases in flat order (each with its
    episode and place in it), then the runtime problems (``--problems``: the active arm's
    alone; they have no recorded action)."""

    def __init__(self, cb, runtime=()) -> None:
        from sequences.cases.case import Case
        from sequences.cases.problem import Action

        # a game's cases before it ended: an expert told time_over leaves, so none is asked
        self.where = [(e, i) for e in cb.episodes for i in range(_played(e.cases))]
        self.runtime = list(runtime)  # (id, problem, record)
        self.actions = [e.cases[i].action.name for e, i in self.where] + [""] * len(self.runtime)
        self.queries = [(e.cases[i], e.team) for e, i in self.where] + [
            (Case(q.scene, Action("none"), q.time), rec.get("team")) for _id, q, rec in self.runtime
        ]

    def __len__(self) -> int:
        """The pool's own cases (the runtime problems come after them)."""
        return len(self.where)

    def runtime_positions(self) -> list[int]:
        return list(range(len(self.where), len(self.where) + len(self.runtime)))

    def history(self, p: int, context: int):
        """The sequence's problems of pool case ``p`` presented after its own ``context``
        recorded cycles (the role ``context``), or None for a runtime problem."""
        from sequences.connecting.build import case_problem, case_problems

        if p >= len(self.where):
            return None
        e, i = self.where[p]
        before = e.predecessors(i, context)
        return e, (*case_problems(before, "context"), case_problem(e.cases[i], after=before[-1] if before else None))

    def mode_history(self, p: int) -> tuple[int | None, str | None]:
        """How long position ``p``'s play mode had been in force in its recording, and the
        mode it followed there (None, None for a runtime problem: not known)."""
        from sequences.connecting.build import mode_history

        if p >= len(self.where):
            return None, None
        e, i = self.where[p]
        return mode_history(e.cases, i)

    def target(self, p: int, last_see: bool):
        """(problem, team, source, lead) of position ``p``: a pool case's problem knows its
        recorded action as its answer."""
        from sequences.cases.problem import Problem
        from sequences.connecting.build import case_problems, see_lead

        if p < len(self.where):
            e, i = self.where[p]
            c = e.cases[i]
            lead = tuple(case_problems(see_lead(e.cases, i), "connecting")) if last_see else ()
            return Problem(c.scene, c.time, c.play_mode, "target", answer=c.action), e.team, f"{e.id}:{i}", lead
        pid, q, rec = self.runtime[p - len(self.where)]
        import attrs

        lead = tuple(rec.get("lead", ())) if last_see else ()
        return attrs.evolve(q, role="target"), rec.get("team"), f"runtime {pid}:{p}", lead


def _run(camp: Path, design: dict, inputs, settings, shard) -> None:
    from sequences.active.imitation import labelled_cases
    from sequences.active.learning import Nearest, measure, steps_of
    from sequences.store.search import CaseIndex

    first, pool_cb, test_cb, runtime = inputs
    learners = _learners(design)
    kmax = max(lr.k for lr in learners)
    started = time.monotonic()
    test = labelled_cases(test_cb)
    pool = _Pool(pool_cb, runtime)
    units = _units(design, shard)
    last = steps_of(design["sizes"])[-1][0]
    kept = [u for u in units if (camp / "units" / f"{u[0]}-s{u[1]}" / f"size-{last}" / "done.json").exists()]
    for arm, seed in kept:
        print(f"{arm} seed {seed}: done before, kept", flush=True)
    units = [u for u in units if u not in kept]
    base_path = camp / "baseline.json"
    if not units and base_path.exists():
        return
    index = CaseIndex(first)
    test_near = Nearest.search(index, test, kmax)
    if not base_path.exists():
        base = {"cases": len(index), "test_cases": len(test), "pool_cases": len(pool),
                "learners": {lr.name: measure(lr, test, test_near) for lr in learners}}  # fmt: skip
        write_output(base_path, json.dumps(base, indent=1) + "\n")
    # the pool against the first case base: what the active arm ranks its first step by
    pool_k = _select_k(design) if design["select"] == "uncertain" else 1
    pool_near = Nearest.search(index, pool.queries, pool_k) if any(arm == "active" for arm, _s in units) else None
    print(f"first case base {len(index)} cases, pool {len(pool)}, test {len(test)} "
          f"({time.monotonic() - started:.0f} s)", flush=True)  # fmt: skip
    for arm, seed in units:
        _unit(camp, design, arm, seed, first, pool, test, test_near, pool_near, learners, settings)


#: options added since the first campaigns, as those were run
_SINCE = {"problems": None, "present": "connected", "select": "uncovered"}


def _extends(saved: dict, design: dict) -> bool:
    """``design`` is the saved one, or it with more seeds and arms (the units it adds are
    new; those done stay as they are)."""
    saved = {**_SINCE, **saved}
    same = {k: v for k, v in saved.items() if k not in ("seeds", "arms")} == {
        k: v for k, v in design.items() if k not in ("seeds", "arms")
    }
    return same and design.get("seeds", 0) >= saved.get("seeds", 0) and set(saved.get("arms", ())) <= set(design["arms"])


def _units(design: dict, shard) -> list[tuple[str, int]]:
    """The (arm, seed) units this part runs, in ARMS order: a shard takes every N-th of the
    units, an active-recorded one goes with its seed's active one (it reads its problems)."""
    arms = [a for a in ARMS if a in design["arms"]]
    units = [(arm, design["seed"] + s) for arm in arms if arm != "active-recorded" for s in range(design["seeds"])]
    if shard is not None:
        units = [u for j, u in enumerate(units) if j % shard[1] == shard[0] - 1]
    if "active-recorded" in arms:
        units += [("active-recorded", seed) for arm, seed in units if arm == "active"]
    return units


def _select_k(design: dict) -> int:
    """How many nearest cases vote for the uncertainty the active arm selects by."""
    return design["weighted_k"] or 5


def _active_picks(camp: Path, seed: int, size: int) -> list:
    path = camp / "units" / f"active-s{seed}" / f"size-{size}" / "chosen.json"
    if not (path.parent / "done.json").exists():
        raise RuntimeError(f"active-recorded seed {seed} size {size}: the active arm's step is not done ({path.parent})")
    return [(int(p), tuple(r)) for p, r in read_json_file(path)["chosen"]]


def _unit(camp, design, arm, seed, first, pool, test, test_near, pool_near, learners, settings) -> None:
    """One arm with one seed, grown step by step to the sizes."""
    import numpy as np

    from sequences.active.learning import (
        draw_order,
        eligible_positions,
        measure,
        rank_for_asking,
        steps_of,
        vote_margins,
    )
    from sequences.cases.case import CaseBase, read_casebase
    from sequences.store.search import CaseIndex

    ud = camp / "units" / f"{arm}-s{seed}"
    eligible = eligible_positions(len(pool), design["pool_share"], seed)
    order = draw_order(eligible, seed, design["draw"])
    taken: list[int] = []
    added_eps: list = []
    near, pnear = test_near, pool_near
    counts = Counter(first.action_counts())
    for size, more in steps_of(design["sizes"]):
        sd = ud / f"size-{size}"
        done = sd / "done.json"
        if done.exists():
            step_eps = list(read_casebase(sd / "added.jsonl").episodes)
            chosen = [p for p, _r in read_json_file(sd / "chosen.json")["chosen"]]
            row = read_json_file(done)
            print(f"{arm} seed {seed} size {size}: done before, kept", flush=True)
        else:
            if sd.exists():
                shutil.rmtree(sd)  # an interrupted step is done again from its start
            sd.mkdir(parents=True)
            t0 = time.monotonic()
            was = set(taken)
            mine = order.tolist() if arm != "active" else eligible.tolist() + pool.runtime_positions()
            left = [p for p in mine if p not in was]
            if arm == "active-recorded":  # the active arm's step, answered as the game did
                picks = _active_picks(camp, seed, size)
            elif arm == "active":
                margin = vote_margins(pnear, _select_k(design)) if design["select"] == "uncertain" else None
                picks = rank_for_asking(pnear.best(), pool.actions, counts, np.array(left, dtype=np.int64), more,
                                        design["threshold"], design["rare_below"], design["rare_share"],
                                        margin)  # fmt: skip
            else:
                picks = [(p, ("random",)) for p in left[:more]]
            write_output(sd / "chosen.json", json.dumps({"chosen": [[int(p), list(r)] for p, r in picks]}) + "\n")
            chosen = [p for p, _r in picks]
            cb_now = CaseBase(tuple(first.episodes) + tuple(added_eps))
            if arm in ("passive", "active-recorded"):
                step_eps, extra = _observed(pool, chosen, f"{arm}-s{seed}-{size}"), {}
            else:
                step_eps, extra = _asked(sd, design, arm, seed, size, pool, picks, cb_now, settings)
            from sequences.cases.case import write_casebase

            write_casebase(sd / "added.jsonl", CaseBase(tuple(step_eps)))
            row = {"arm": arm, "seed": seed, "size": size, "asked_for": len(chosen),
                   "step_added": sum(len(e.cases) for e in step_eps), **extra}  # fmt: skip
        taken += chosen
        added_eps += step_eps
        step_cb = CaseBase(tuple(step_eps))
        counts.update(step_cb.action_counts())
        if len(step_cb.cases):
            step_index = CaseIndex(step_cb)
            near = near.grown(step_index, test)
            if arm == "active":  # what the next step ranks by: the pool against the case base as it is now
                pnear = pnear.grown(step_index, pool.queries)
        if not done.exists():
            row["added"] = sum(len(e.cases) for e in added_eps)
            row["cases"] = len(first.cases) + row["added"]
            row["learners"] = {lr.name: measure(lr, test, near) for lr in learners}
            row["seconds"] = round(time.monotonic() - t0, 1)
            write_output(done, json.dumps(row, indent=1) + "\n")
            lead = row["learners"][learners[0].name]
            print(f"{arm} seed {seed} size {size}: {row['added']} cases added, global F {lead['global_f']:.3f}, "
                  f"coverage {lead['coverage']:.3f} ({row['seconds']} s)", flush=True)  # fmt: skip


def _observed(pool: _Pool, chosen: list[int], eid: str) -> list:
    """The pool's cases ``chosen`` as observed: their recorded actions, an episode per team."""
    import attrs

    from sequences.cases.case import Episode

    by_team: dict = {}
    for p in chosen:
        if p >= len(pool):
            continue  # a runtime problem: no recorded action
        e, i = pool.where[p]
        by_team.setdefault(e.team, []).append((e, e.cases[i]))
    out = []
    for team, items in sorted(by_team.items(), key=lambda kv: str(kv[0])):
        name = eid + (f"-{team}" if len(by_team) > 1 else "")
        cases = tuple(attrs.evolve(c, episode=name, index=j, source=f"observed: {e.id}:{c.index}")
                      for j, (e, c) in enumerate(items))  # fmt: skip
        out.append(Episode(name, cases, team, source=f"observed: {len(cases)} cases of the pool"))
    return out


def _asked(sd: Path, design: dict, arm: str, seed: int, size: int, pool: _Pool, picks, cb_now, settings):
    """The step's problems put to the expert: connected to the case base as it is now,
    presented, the answers as cases."""
    import attrs

    from sequences.active.acquire import Target, answers_as_episodes
    from sequences.active.mining import ProblemOfInterest, ProblemsWriter
    from sequences.cases.caselog import read_caselog
    from sequences.cases.seqfile import write_sequences
    from sequences.connecting.build import connect_problems
    from sequences.store.search import CaseIndex

    from .acquire import present_round, rare_answers
    from .daemons import case_logs_of

    targets = []
    for k, (p, reasons) in enumerate(picks):
        problem, team, source, lead = pool.target(p, design["last_see"])
        targets.append(Target(f"{arm}{seed}-{size}-p{k}", problem, tuple(reasons), 0.0, team, source, lead))
    with ProblemsWriter(sd / "problems.jsonl", {"source": f"learning {arm}", "seed": seed, "size": size}, len(targets)) as out:
        for t in targets:
            ep, _sep, ix = t.source.rpartition(":")
            known = t.problem.answer.name if t.problem.answer is not None else "none"
            out.write(ProblemOfInterest(ep, int(ix), t.problem.time, t.reasons, 0.0, None, known, 0.0, t.team),
                      t.problem, t.lead)  # fmt: skip
    seqs = []
    if design["present"] == "own-history":  # each pool problem after its own recorded cycles
        from sequences.cases.problem import Sequence
        from sequences.connecting.build import episode_header

        rest = []
        for t, (p, _r) in zip(targets, picks, strict=True):
            own = pool.history(p, design["context"])
            if own is None:
                rest.append(t)
                continue
            e, problems = own
            header = episode_header(t.id, e, "experiment", target=t.source, extra=(("own_history", True),))
            seqs.append(Sequence(header, problems))
    else:
        rest = targets
    index = CaseIndex(cb_now)
    at = {t.id: p for t, (p, _r) in zip(targets, picks, strict=True)}
    for team in sorted({t.team for t in rest}, key=str):
        mine = [t for t in rest if t.team == team]
        ages, befores = zip(*(pool.mode_history(at[t.id]) for t in mine), strict=True)
        seqs += connect_problems(index, [(t.id, t.problem) for t in mine], design["alpha"], design["context"],
                                 team=team, leads=[t.lead for t in mine], mode_ages=list(ages),
                                 modes_before=list(befores))  # fmt: skip
    if design["timing"] != "follow":  # real time: the recorded cycle lengths and offsets
        seqs = [attrs.evolve(q, header=attrs.evolve(q.header, timing=design["timing"])) for q in seqs]
    write_sequences(sd / "sequences.jsonl", seqs)
    with (sd / "run.txt").open("w", encoding="utf-8") as run_out:
        result = present_round(settings, sd, run_out, given_team=design["team"])
    records = [c for path in case_logs_of(sd / "cases.jsonl") for c in read_caselog(path).cases]
    by_id = {t.id: t for t in targets}
    eps = answers_as_episodes(size, records, by_id, False, design["expert"])
    name = f"{arm}-s{seed}-{size}"
    eps = [attrs.evolve(e, id=name + e.id.removeprefix(f"active-r{size}"),
                        cases=tuple(attrs.evolve(c, episode=name + e.id.removeprefix(f"active-r{size}")) for c in e.cases))
           for e in eps]  # fmt: skip
    rare = {t.id: t for t in targets if "rare" in t.reasons}
    asked, answered = rare_answers(records, rare)
    agree = [(rec.answer.name, rec.action.name) for rec in records if rec.role == "target" and rec.answer is not None]
    return eps, {
        "targets": len(targets),
        "reasons": dict(Counter(r for t in targets for r in t.reasons)),
        "rare_answered": {str(k): {"asked": asked[k], "answered_so": answered[k]} for k in sorted(asked, key=str)},
        "answers": dict(Counter(rec.action.name for rec in records if rec.role == "target")),
        "recorded": dict(Counter(t.problem.answer.name for t in targets if t.problem.answer is not None)),
        "runtime": sum(t.source.startswith("runtime ") for t in targets),
        "answered_as_recorded": sum(a == b for a, b in agree) / len(agree) if agree else None,
        "presented": result.get("cases"),
    }


# -- the report ----------------------------------------------------------------------------


def is_learning(saved: dict | None) -> bool:
    return bool(saved) and (saved.get("design") or {}).get("experiment") == KIND


def _rows(camp: Path) -> list[dict]:
    rows = []
    for done in sorted((camp / "units").glob("*/size-*/done.json")):
        rows.append(read_json_file(done))
    return rows


def learning_report(camp: Path) -> dict:
    """report.json, report.md and the plots from the folder's steps done."""
    from sequences.active.learning import curves, summary

    from .plots import NOT_DRAWN, available, learning_plot

    saved = read_json_file(camp / "campaign.json")
    design = saved["design"]
    base = read_json_file(camp / "baseline.json")
    rows = _rows(camp)
    learners = _learners(design)
    curve = curves(rows, base["learners"])
    sums = {lr.name: summary(curve.get(lr.name, {})) for lr in learners}
    lead = learners[0].name
    data = {
        "design": design,
        "learners": [lr.as_json() for lr in learners],
        "first_case_base": base["cases"],
        "test_cases": base["test_cases"],
        "pool_cases": base["pool_cases"],
        "summary": {"learner": lead, **sums[lead]},
        "summaries": sums,
        "curves": curve,
        "steps": len(rows),
    }
    write_output(camp / "report.json", json.dumps(data, indent=1) + "\n")
    pictures = []
    if available() and rows:
        for lr in learners:
            slug = lr.name.replace(" ", "-")
            learning_plot(camp / f"learning-{slug}.png", curve[lr.name], f"learner {lr.name}: global F against cases added")
            pictures.append(f"![global F against cases added, learner {lr.name}](learning-{slug}.png)")
        learning_plot(camp / "learning-paper.png", curve[lead], f"learner {lead}: global F (dash, turn, kick) against cases added",
                      key="paper_f")  # fmt: skip
        pictures.append(f"![global F over dash, turn and kick against cases added, learner {lead}](learning-paper.png)")
        kicks = curve[lead]
        if any("kick" in p["f"] for pts in kicks.values() for p in pts):
            learning_plot(camp / "learning-kick.png", kicks, f"learner {lead}: F of kick against cases added", "kick")
            pictures.append(f"![F of kick against cases added, learner {lead}](learning-kick.png)")
    elif rows:
        pictures.append(NOT_DRAWN)
    write_output(camp / "report.md", _markdown(data, pictures))
    return data


def _ci(m: dict) -> str:
    if m.get("mean") is None:
        return ""
    if m.get("low") is None:
        return f"{m['mean']:.3f}"
    return f"{m['mean']:.3f} [{m['low']:.3f}, {m['high']:.3f}]"


def _words(s: dict, lead: str) -> list[str]:
    if "active_minus_passive" not in s:
        return ["Not both the active and the passive arm have a step done: no comparison yet."]
    d, apart = s["active_minus_passive"], s["intervals_apart"]
    how = "above" if d > 0 else "below"
    sure = ("and their 95% intervals over seeds are apart" if apart
            else "but their 95% intervals over seeds overlap" if apart is False
            else "(one seed: no interval)")  # fmt: skip
    out = [f"With the learner {lead}, at {s['size']} cases added the active arm's global F on the test set is "
           f"{abs(d):.3f} {how} the passive arm's, {sure}."]  # fmt: skip
    if "random_minus_passive" in s:
        out.append(f"The expert's answers to random problems ({s['random_minus_passive']:+.3f} against passive) say what "
                   "asking costs or gives by itself; the active arm against them "
                   f"({s['active_minus_random']:+.3f}) what choosing the problems adds.")  # fmt: skip
    if "active_recorded_minus_passive" in s:
        out.append(f"The active arm's problems with their recorded actions instead of the expert's answers "
                   f"({s['active_recorded_minus_passive']:+.3f} against passive; the active arm "
                   f"{s['active_minus_active_recorded']:+.3f} against them) say what choosing gives with the "
                   "answers the game gave, and what the answers through the product cost.")  # fmt: skip
    pa = s.get("paper_actions") or {}
    if "active_minus_passive" in pa:
        sure = ("apart" if pa["intervals_apart"] else "overlapping" if pa["intervals_apart"] is False else "none: one seed")
        out.append(f"Over the paper's actions (dash, turn, kick) only: active minus passive {pa['active_minus_passive']:+.3f} "
                   f"(intervals {sure})"
                   + (f", random minus passive {pa['random_minus_passive']:+.3f}" if "random_minus_passive" in pa else "")
                   + (f", active-recorded minus passive {pa['active_recorded_minus_passive']:+.3f}"
                      if "active_recorded_minus_passive" in pa else "") + ".")  # fmt: skip
    by = s.get("active_minus_passive_by_action") or {}
    if by:
        out.append("Per action, active minus passive: " + ", ".join(f"{a} {v:+.3f}" for a, v in by.items()) + ".")
    return out


def _markdown(data: dict, pictures: list[str]) -> str:
    d = data["design"]
    lead = data["summary"]["learner"]
    lines = [
        "# The learner's curve: watching longer against asking",
        "",
        f"First case base `{d['case_base']}` ({data['first_case_base']} cases); pool {', '.join(f'`{p}`' for p in d['pool'])} "
        f"({data['pool_cases']} cases, drawn {d['draw']}, share {d['pool_share']:g} a seed); test {', '.join(f'`{p}`' for p in d['test'])} "
        f"({data['test_cases']} cases). Expert `{d['expert']}` ({d['clock']} clock"
        + (", as observed" if d.get("as_observed") else "") + f"); seeds {d['seeds']} from {d['seed']}; sizes "
        f"{', '.join(str(s) for s in d['sizes'])}; T {d['threshold']}, rare below {d['rare_below']} "
        f"(at most {d['rare_share']:g} of a step), alpha {d['alpha']}, context {d['context']}"
        + (", last see" if d.get("last_see") else "") + ".",
        "",
        "Learners: " + "; ".join(
            f"`{x['name']}` (k {x['k']}, {x['vote']}, T {x['threshold']}, adapt {x['adapt']})" for x in data["learners"]
        ) + ".",
        "",
        *_words(data["summary"], lead),
        "",
    ]  # fmt: skip
    for name, per_arm in data["curves"].items():
        actions = sorted({a for pts in per_arm.values() for p in pts for a in p["f"]})
        lines += [
            f"## Learner {name}",
            "",
            "Global F, coverage at T and F per action on the test set: mean over seeds [95% interval].",
            "",
            "| arm | size | cases added (mean) | seeds | global F | global F (dash, turn, kick) | coverage | "
            + " | ".join(f"F {a}" for a in actions) + " |",
            "| --- | --- | --- | --- | --- | --- | --- | " + " | ".join("---" for _a in actions) + " |",
        ]
        for arm, points in per_arm.items():
            for p in points:
                lines.append(f"| {arm} | {p['size']} | {p['added']['mean']:.0f} | {p['seeds']} | {_ci(p['global_f'])} | "
                             f"{_ci(p.get('paper_f', {}))} | "
                             f"{_ci(p['coverage'])} | " + " | ".join(_ci(p['f'].get(a, {})) for a in actions) + " |")  # fmt: skip
        s = data["summaries"].get(name) or {}
        if name != lead and s:
            lines += ["", *_words(s, name)]
        lines.append("")
    lines += [*pictures, ""]
    lines.append("Each step's folder (`units/ARM-sSEED/size-N/`) holds the cases it took from the pool (`chosen.json`), "
                 "for the asked arms the problems, sequences and the expert's case log, and the cases added (`added.jsonl`).")  # fmt: skip
    return "\n".join(lines) + "\n"


def merge_learning(folders: list[Path], out: Path) -> int:
    """The parts of one learning campaign (``--shard``) joined in ``out``: their steps
    copied, the report made."""
    saved = [read_json_file(f / "campaign.json") for f in folders]
    if any(s["design"] != saved[0]["design"] for s in saved):
        print("fakeserver experiment merge: the campaigns were designed with different options; "
              "only shards of one campaign merge", file=sys.stderr)  # fmt: skip
        return 2
    out.mkdir(parents=True, exist_ok=True)
    for f in folders:
        if f.resolve() == out.resolve():
            continue
        for unit in sorted((f / "units").glob("*")):
            dest = out / "units" / unit.name
            if dest.exists():
                shutil.rmtree(dest)
            shutil.copytree(unit, dest)
        if not (out / "baseline.json").exists() and (f / "baseline.json").exists():
            shutil.copy2(f / "baseline.json", out / "baseline.json")
    write_output(out / "campaign.json", json.dumps({**saved[0], "shard": None, "merged": [str(f) for f in folders]}, indent=1) + "\n")
    learning_report(out)
    print(f"wrote {out / 'report.md'}")
    return 0
