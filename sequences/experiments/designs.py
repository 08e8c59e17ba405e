"""The paper's Section 6 as experiment designs, and their scoring (``fakeserver experiment``
presents them; ``docs/experiments.md``).

A design is a list of :class:`Trial`: a sequence to present, with the experiment, the
condition and the run it belongs to in its header (``extra``), so that a campaign's sequence
file alone says what every case log line was for. The scored problems of a trial are its
``target`` ones; ``context`` and ``connecting`` problems are shown, not scored.

* :func:`ordering_trials` (Table 1, rows 1-2): each episode whole, in original order and in
  random order (a new seed each run).
* :func:`connecting_trials` (Section 6.2, rows 3-4): a random case, the 20 cases ending at it,
  1-10 of those just before it removed; the gap bridged by Algorithm 1 (``with``) or left
  open (``without``); the last case scored (``score="every"``: every real case).
* :func:`mining_trials` (Section 6.3): secondary problems whose action is rare in the primary
  (``mined``) against as many drawn at random (``random``), each connected from its nearest
  primary case.
* :func:`depth_trials` (future work): a target after 0, 1, 2, 4, ... real cycles of context.
* :func:`hidden_state` (future work): near-identical problems answered differently.

Every design is seeded; :func:`shard` splits one into disjoint parts whose union is the
whole, so that ``--shard K/N`` runs on N machines give the unsharded campaign's figures.
Scoring (:func:`score`, :mod:`sequences.experiments.scoring`, re-exported here) gives per run the paper's measures (:mod:`sequences.experiments.evaluation`),
and per condition their mean over runs with a 95% confidence interval.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Iterator

import attrs
import numpy as np
import pyarrow.compute as pc

from ..cases.case import Case, CaseBase
from ..cases.problem import Sequence
from ..connecting.build import (
    bridge_pairs,
    case_problem,
    case_problems,
    connect_problems,
    episode_header,
    loop_options,
    method_of,
    see_lead,
    seen_last,
)
from ..store.search import CaseIndex
from .ablation import ablated_problems, check_components
from .hidden_state import HiddenPair, answers_case_base, hidden_state
from .scoring import (
    PAPER_ACTIONS,
    PAPER_MINING,
    PAPER_TABLE1,
    Answer,
    answered_ids,
    answers_from_caselog,
    mean_interval,
    score,
    trial_of,
)
from .shards import parse_shard, shard

__all__ = [
    "EXPERIMENTS",
    "PAPER_ACTIONS",
    "PAPER_TABLE1",
    "PAPER_MINING",
    "DEPTHS",
    "Trial",
    "Answer",
    "HiddenPair",
    "trial_of",
    "ordering_trials",
    "connecting_trials",
    "connecting_runs",
    "target_class",
    "mining_trials",
    "depth_trials",
    "shard",
    "parse_shard",
    "answers_from_caselog",
    "answered_ids",
    "score",
    "mean_interval",
    "hidden_state",
    "answers_case_base",
]

EXPERIMENTS = ("ordering", "connecting", "mining", "depth", "hidden-state")
DEPTHS = (0, 1, 2, 4, 8, 16, 32)


@attrs.frozen
class Trial:
    """One sequence of an experiment: which condition of which run it presents."""

    experiment: str
    condition: str
    run: int
    sequence: Sequence

    @property
    def id(self) -> str:
        return self.sequence.id


def _tagged(
    seq: Sequence, trial_id: str, experiment: str, condition: str, run: int, **more
) -> Sequence:
    extra = dict(seq.header.extra)
    extra.update({"experiment": experiment, "condition": condition, "run": run, **more})
    header = attrs.evolve(seq.header, id=trial_id, extra=tuple(extra.items()))
    return Sequence(header, seq.problems)


def _played(cases) -> tuple:
    """The cases before the game ended: an expert told ``time_over`` leaves (as at a real
    game's end), so no design presents what follows it. Of a stored episode, a view of its
    rows found from the play-mode column (no case made)."""
    column = getattr(cases, "column", None)
    if column is not None:
        i = pc.index(column("play_mode"), "time_over").as_py()
        return cases if i < 0 else cases[:i]
    for i, c in enumerate(cases):
        if c.play_mode == "time_over":
            return tuple(cases[:i])
    return tuple(cases)


def _last_seen(cases):
    """The last of ``cases`` with a see (the last one if none has)."""
    return next((c for c in reversed(cases) if c.scene.objects is not None), cases[-1])


def _rng(seed: int, experiment: str, run: int) -> np.random.Generator:
    return np.random.default_rng([seed, EXPERIMENTS.index(experiment), run])


def _shuffled(trials: list[Trial], rng: np.random.Generator) -> list[Trial]:
    """A run's trials in a seeded random order: a world-model expert keeps its state from one
    sequence to the next, so no condition always follows another."""
    return [trials[i] for i in rng.permutation(len(trials))]


# ------------------------------------------------------------------------------- designs


def ordering_trials(
    cb: CaseBase,
    runs: int = 1,
    seed: int = 0,
    max_cases: int | None = None,
    stretch: tuple[int, int] | None = None,
) -> list[Trial]:
    """Each episode (the cases of the game times ``stretch`` when given, and of those the
    first ``max_cases``) in original and in random order (a new seed each run; a case with
    no see shown with its player's last, :func:`seen_last`), every case scored. The header
    names the case each step shows (``cases``): :mod:`sequences.experiments.agreement`."""
    out = []
    for run in range(runs):
        rng = _rng(seed, "ordering", run)
        trials = []
        for e in cb.episodes:
            played = _played(e.cases)
            if stretch is not None:
                played = tuple(c for c in played if stretch[0] <= c.time <= stretch[1])
            cases = list(played[:max_cases] if max_cases else played)
            if not cases:
                continue
            for order in ("original", "random"):
                if order == "random":
                    cases = seen_last(cases)
                    cases = [cases[i] for i in rng.permutation(len(cases))]
                tid = f"ordering/r{run:02d}/{e.id}/{order}"
                seq = Sequence(episode_header(tid, e, "experiment"), tuple(case_problems(cases)))
                shown = [int(c.index) for c in cases]
                seq = _tagged(seq, tid, "ordering", order, run, cases=shown)
                trials.append(Trial("ordering", order, run, seq))
        out += _shuffled(trials, rng)
    return out


def _eligible(cb: CaseBase, before: int) -> list[tuple[int, int]]:
    """(episode number, case index) of every case with at least ``before`` cases before it."""
    return [(n, i) for n, e in enumerate(cb.episodes) for i in range(before, len(_played(e.cases)))]


def target_class(case) -> str:
    """Which class of target a case is, for where the gap lies (the report's table): with a
    see of its own or not, in play on or in another play mode."""
    see = "with a see" if case.scene.objects is not None else "without a see"
    return f"{see}, {'play on' if case.play_mode == 'play_on' else 'other play modes'}"


def _connecting_pair(episode, kept, steps, role, name, run, tag, whole=None) -> list[Trial]:
    """The two trials of one gap: ``with`` the connecting ``steps`` and ``without`` them,
    the real cases kept before the target; and, given the ``whole`` window, the control:
    the same target after every case of its window, none removed, and the ablation's
    conditions (``tag["ablate"]``: that window with one component of the removed cases from
    the jump, or from ``steps`` where ``tag["ablate_from"]`` is ``connector``)."""
    real = case_problems(kept[:-1], role)
    lead = tag.get("lead") or []
    if lead:  # the see the target is decided on, in its cycle, and the see-less ones since
        shown = [case_problem(lead[0], "connecting", after=kept[-2], cut=True)]
        shown += case_problems(lead[1:], "connecting", after=lead[0])
        last = case_problem(kept[-1], "target", after=lead[-1])
    else:
        shown = []
        last = case_problem(kept[-1], "target", after=kept[-2], cut=True)
    conditions = [("with", [*real, *steps, *shown, last]), ("without", [*real, *shown, last])]
    if whole is not None:
        target = case_problem(whole[-1], "target", after=whole[-2])
        conditions.append(("whole", [*case_problems(whole[:-1], role), target]))
    donor = steps if tag["ablate_from"] == "connector" else None
    for component in tag["ablate"]:
        problems = ablated_problems(whole, tag["removed"], (component,), role, donor)
        conditions.append((f"ablate-{component}", problems))
    out = []
    for condition, problems in conditions:
        tid = f"connecting/{name}/{condition}"
        alpha = tag["alpha"] if condition == "with" else None
        header = episode_header(tid, episode, "experiment", alpha=alpha, target=kept[-1].key)
        seq = _tagged(
            Sequence(header, tuple(problems)),
            tid,
            "connecting",
            condition,
            run,
            removed=tag["removed"],
            score=tag["score"],
            connecting=len(steps),
            mode=tag["mode"],
            method=method_of(tag["connector"]),
            target_class=target_class(kept[-1]),
            **({"lead": len(lead)} if lead else {}),
            **loop_options(tag["connector"]),
            **({"ablated": condition.removeprefix("ablate-")} if condition.startswith("ablate-") else {}),
        )
        out.append(Trial("connecting", condition, run, seq))
    return out


def connecting_trials(cb: CaseBase, *args, **kwargs) -> list[Trial]:
    """The paper's Section 6.2, every run's trials in one list (:func:`connecting_runs`,
    whose arguments these are)."""
    return [t for run in connecting_runs(cb, *args, **kwargs) for t in run]


def connecting_runs(
    cb: CaseBase,
    runs: int = 25,
    per_run: int = 100,
    seed: int = 0,
    alpha: float = 0.05,
    window: int = 20,
    remove: tuple[int, int] = (1, 10),
    score: str = "last",
    mode: str = "absolute",
    connector=None,
    control: bool = False,
    ablate: Iterable[str] = (),
    ablate_from: str = "jump",
    last_see: bool = False,
) -> Iterator[list[Trial]]:
    """The paper's Section 6.2: per run, ``per_run`` cases drawn at random; for each, the
    ``window`` cases ending at it, a random ``remove[0]..remove[1]`` of those just before it
    removed, and two sequences: ``with`` the gap bridged by Algorithm 1 at ``alpha``,
    ``without`` it (``control``: and ``whole``, the window with none removed, the ceiling
    connecting is measured against). ``score``: ``last`` (the paper: the last case is the target, the others
    context) or ``every`` (every real case is scored). ``mode``: what alpha bounds
    (:mod:`sequences.connecting.connectors`: a share of each attribute's range, or of its change).
    ``connector``: the world walked instead of Algorithm 1 (:func:`sequences.connecting.build.bridge_pairs`).
    ``ablate``: components (:mod:`sequences.experiments.ablation`, ``all`` for every one at once), each a
    condition ``ablate-<component>``: the whole window with that component of the removed
    cases taken from the jump (``ablate_from="connector"``: from the connecting steps).
    ``last_see``: a target without a see of its own whose player's last see (:func:`see_lead`)
    was in a removed cycle is shown after that see, in its cycle, and the see-less cycles
    since, in every condition but the control (which has them): the connection ends in the
    see's cycle, and the jump lands there.

    The trials come a run at a time (each run's in its presented, shuffled order) as soon as
    they are made, so that a campaign can present the first runs while it designs the next;
    the arguments are checked at once, before the first run is made."""
    if score not in ("last", "every"):
        raise ValueError(f"score must be last or every, not {score!r}")
    lo, hi = remove
    if not 1 <= lo <= hi <= window - 2:
        raise ValueError(f"remove must be within 1..{window - 2}, not {lo}..{hi}")
    ablate = tuple(ablate)
    if ablate_from not in ("jump", "connector"):
        raise ValueError(f"ablate_from is jump or connector, not {ablate_from!r}")
    if ablate and not control:
        raise ValueError("the ablation is measured against the control: it needs control (--control)")
    check_components(ablate)
    if last_see and ablate and ablate_from == "connector":
        raise ValueError("the ablation from the connector's steps is not made with last_see")
    pool = _eligible(cb, window - 1)
    if not pool:
        raise ValueError(f"no episode has {window} cases")
    role = "target" if score == "every" else "context"

    def each_run() -> Iterator[list[Trial]]:
        for run in range(runs):
            rng = _rng(seed, "connecting", run)
            picks = rng.choice(len(pool), size=per_run, replace=len(pool) < per_run)
            cuts = rng.integers(lo, hi + 1, size=per_run)
            kept_all: list[list[Case]] = []
            windows: list = []
            leads: list[list[Case]] = []
            for p, k in zip(picks.tolist(), cuts.tolist(), strict=True):
                n, i = pool[p]
                # made once (a stored episode's slice is a view: each reading makes its cases)
                cases = tuple(cb.episodes[n].cases[i - window + 1 : i + 1])
                kept_all.append([*cases[: window - 1 - k], cases[-1]])
                windows.append(list(cases) if control or ablate else None)
                lead = see_lead(cases, window - 1) if last_see else []
                # only a see that was removed: one kept is shown in its cycle already
                leads.append(lead if lead and lead[0].index > kept_all[-1][-2].index else [])
            # every gap of the run in one batch (of Algorithm 1, or the world walked)
            # the world walk starts from the last kept case with a see (a cycle without one shows
            # no world); Algorithm 1, the paper's, from the case before the gap as it is
            starts = [_last_seen(kept[:-1]) if connector is not None else kept[-2] for kept in kept_all]
            # the connection ends at the target, or at the see it is decided on
            ends_at = [lead[0] if lead else kept[-1] for kept, lead in zip(kept_all, leads, strict=True)]
            ends = [(case_problem(s), case_problem(e)) for s, e in zip(starts, ends_at, strict=True)]
            teams = [cb.episodes[pool[p][0]].team for p in picks.tolist()]
            cycles = [e.index - s.index for s, e in zip(starts, ends_at, strict=True)]
            bridges = bridge_pairs(ends, alpha, team=teams, mode=mode, connector=connector, cycles=cycles)
            trials = []
            for t, (kept, bridge, p, k, whole, lead) in enumerate(
                zip(kept_all, bridges, picks.tolist(), cuts.tolist(), windows, leads, strict=True)
            ):
                episode = cb.episodes[pool[p][0]]
                tag = dict(
                    removed=k, score=score, mode=mode, connector=connector, alpha=alpha,
                    ablate=ablate, ablate_from=ablate_from, lead=lead,
                )
                trials += _connecting_pair(
                    episode, kept, bridge, role, f"r{run:02d}/t{t:03d}", run, tag, whole
                )
            yield _shuffled(trials, rng)

    return each_run()


def mining_trials(
    primary: CaseBase,
    secondary: CaseBase,
    rare: str = "kick",
    alpha: float = 0.05,
    context: int = 0,
    seed: int = 0,
    limit: int | None = None,
    index: CaseIndex | None = None,
    connector=None,
    last_see: bool = False,
    as_faced: bool = False,
    own_history: bool = False,
) -> list[Trial]:
    """Section 6.3: the secondary cases whose action is ``rare`` (``mined``; at most
    ``limit``, drawn at random when there are more), against as many secondary cases drawn at
    random (``random``); each connected from its nearest primary case (``context`` of that
    case's predecessors first) at ``alpha``. ``last_see``: a case of a cycle without a see
    (its own holds no world, no ball, to answer from) is shown after the see its player last
    had, in that see's cycle, and the see-less cycles since (:func:`see_lead`): the
    connection ends in the see's cycle and runs on, clock going, to the case. ``as_faced``:
    each trial's header names the secondary player who faced the problem and its game (so
    that ``--as-observed`` places the expert there, in that player's role), not the nearest
    primary case's. ``own_history``: no connection at all, the control of mining: each
    problem after its own ``context`` cycles of the secondary episode, as the player who
    faced it (what the expert answers with the history the problem really had)."""
    rng = _rng(seed, "mining", 0)
    cases = []  # (episode, case, its lead)
    for e in secondary.episodes:
        played = _played(e.cases)
        for i, c in enumerate(played):
            cases.append((e, c, see_lead(played, i) if last_see else []))
    mined = [j for j, (_e, c, _lead) in enumerate(cases) if c.action.name == rare]
    if not mined:
        raise ValueError(f"the secondary case base has no {rare!r} case")
    if limit is not None and len(mined) > limit:
        mined = sorted(rng.choice(mined, size=limit, replace=False).tolist())
    drawn = sorted(
        rng.choice(len(cases), size=len(mined), replace=len(cases) < len(mined)).tolist()
    )
    trials = []
    if own_history:
        for condition, chosen in (("mined", mined), ("random", drawn)):
            for j in chosen:
                e, c = cases[j][0], cases[j][1]
                before = e.predecessors(c.index, context)
                problems = (*case_problems(before, "context"), case_problem(c, after=before[-1] if before else None))
                tid = f"mining/r00/{condition}/{c.key}"
                header = episode_header(tid, e, "experiment", target=c.key, extra=(("own_history", True),))
                trials.append(
                    Trial("mining", condition, 0, _tagged(Sequence(header, problems), tid, "mining", condition, 0, rare=rare))
                )
        return _shuffled(trials, rng)
    index = index if index is not None else CaseIndex(primary)
    for condition, chosen in (("mined", mined), ("random", drawn)):
        targets = [(cases[j][1].key, case_problem(cases[j][1])) for j in chosen]
        # the observer's team per problem (which players are teammates for the similarity)
        by_team = defaultdict(list)
        leads = defaultdict(list)
        faced = defaultdict(list)
        for j, tgt in zip(chosen, targets, strict=True):
            by_team[cases[j][0].team].append(tgt)
            leads[cases[j][0].team].append(case_problems(cases[j][2], "connecting"))
            faced[cases[j][0].team].append(cases[j][0])
        for team, group in by_team.items():
            for t, seq in enumerate(
                connect_problems(
                    index, group, alpha, context, team=team, connector=connector, leads=leads[team],
                    players=faced[team] if as_faced else None,
                )
            ):
                key = group[t][0]
                tid = f"mining/r00/{condition}/{key}"
                trials.append(
                    Trial(
                        "mining", condition, 0,
                        _tagged(seq, tid, "mining", condition, 0, rare=rare),  # connect_problems names the loop's options
                    )
                )
    return _shuffled(trials, rng)


def depth_trials(
    cb: CaseBase, targets: int = 100, depths: Iterable[int] = DEPTHS, seed: int = 0, runs: int = 1
) -> list[Trial]:
    """The same ``targets`` cases (drawn once) each after ``d`` real cases of context for
    every ``d`` in ``depths``; condition ``d<d>``."""
    depths = sorted(set(int(d) for d in depths))
    if not depths or depths[0] < 0:
        raise ValueError("depths are counts of cycles, 0 or more")
    pool = _eligible(cb, depths[-1])
    if not pool:
        raise ValueError(f"no episode has {depths[-1] + 1} cases")
    picks = _rng(seed, "depth", 0).choice(len(pool), size=targets, replace=len(pool) < targets)
    out = []
    for run in range(runs):
        rng = _rng(seed, "depth", run + 1)
        trials = []
        for t, p in enumerate(picks.tolist()):
            n, i = pool[p]
            episode = cb.episodes[n]
            target = episode.cases[i]
            for d in depths:
                before = episode.predecessors(i, d)
                problems = [
                    *case_problems(before, "context"),
                    case_problem(target, after=before[-1] if before else None),
                ]
                tid = f"depth/r{run:02d}/t{t:03d}/d{d:02d}"
                header = episode_header(tid, episode, "experiment", target=target.key)
                seq = _tagged(
                    Sequence(header, tuple(problems)), tid, "depth", f"d{d}", run, depth=d
                )
                trials.append(Trial("depth", f"d{d}", run, seq))
        out += _shuffled(trials, rng)
    return out
