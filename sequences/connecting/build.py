"""Making sequences: stretches of observed episodes, and connections to problems of interest.

* :func:`episode_stretch`: the cases of an episode between two times as problems with their
  known answers, in the original order, shuffled (the paper's ordering experiment, section
  6.2) or reversed, optionally with gaps cut out and bridged by connectors (section 6.3).
* :func:`connect_problems`: for each problem of interest, the most similar case of a case
  base, the ``context`` real cases before it in its episode as warm-up, then the connecting
  problems from that case to the problem of interest (all connections in one batch).
"""

from __future__ import annotations

import functools
import json

import attrs
import numpy as np

from ..cases.case import Case, CaseBase, Episode
from ..cases.problem import Problem, Sequence, SequenceHeader
from ..store.search import CaseIndex
from .connectors import SceneTable, connect_many

__all__ = ["case_problem", "case_problems", "seen_last", "see_lead", "LEAD_MOST", "lead_scene", "mode_age", "mode_before", "mode_history", "episode_header", "episode_stretch", "bridge_pairs", "method_of", "loop_options", "connect_problem", "connect_problems"]


def case_problem(
    case: Case, role: str = "target", after: Case | None = None, cut: bool = False
) -> Problem:
    """A case as a problem whose known answer is the case's action. ``after``: the case
    presented just before it; where that is its predecessor in the episode and the recorded
    clock stood still between them, so does the wire time. ``cut``: the cases between
    ``after`` and this one were left out (in order: a gap of the connecting experiment or a
    cut stretch); where both have one time the clock stood still across them too (it never
    goes back)."""
    stopped = (
        case.clock_stopped
        and after is not None
        and after.episode == case.episode
        and (
            after.index + 1 == case.index
            or (cut and after.index < case.index and after.time == case.time)
        )
    )
    return Problem(
        case.scene,
        case.time,
        case.play_mode,
        role,
        case.see_offset_ms,
        case.action,
        stopped,
        case.cycle_ms,
        case.since_init_ms,
        case.answer_offset_ms,
    )


def seen_last(cases, last=None) -> list:
    """``cases`` (in their episode's order) with each one that has no see of its own given
    the see its player last had: that of the last case before it with one (``last``: the
    objects seen before the first). For presenting them out of order: in the original order
    the agent still has that see when such a case comes (an agent on the follow timing is
    even sent it again); after another case it would have that one's instead, and the same
    case would not be the same problem in both orders."""
    out = []
    for c in cases:
        if c.scene.objects is not None:
            last = c.scene.objects
        elif last is not None:
            c = attrs.evolve(c, scene=attrs.evolve(c.scene, objects=last))
        out.append(c)
    return out


#: how many cycles back a see-less case's see is looked for (a player always sees within a
#: few: every other cycle in normal view on synch see, two of three on classic timing)
LEAD_MOST = 8


def see_lead(cases, i: int, most: int = LEAD_MOST) -> list:
    """The cases a see-less ``cases[i]`` is decided on: from the last case before it with a
    see (its player's last see, ``len(lead)`` cycles old at ``cases[i]``) up to it, without
    it; the cases after that see have none. Empty where ``cases[i]`` has a see of its own or
    none of the ``most`` cases before it has one (``cases``: an episode's, in order)."""
    if cases[i].scene.objects is not None:
        return []
    for j in range(i - 1, max(-1, i - 1 - most), -1):
        if cases[j].scene.objects is not None:
            return [cases[k] for k in range(j, i)]
    return []


def mode_age(cases, i: int) -> int:
    """How many cycles before ``cases[i]`` its play mode had been in force in its recording:
    the cases just before it with the same play mode (``cases``: an episode's, in order).
    An agent acts on a new play mode some cycles after the referee announced it (helios-base
    turns two or three cycles after a goal, then moves): a connection to ``cases[i]``
    announces the mode as many cycles before it (:func:`connect_problems`, ``mode_ages``)."""
    mode, j = cases[i].play_mode, i
    while j > 0 and cases[j - 1].play_mode == mode:
        j -= 1
    return i - j


def mode_before(cases, i: int) -> str | None:
    """The play mode ``cases[i]``'s mode followed in its recording (play_on before a goal,
    or before the second half's before_kick_off); None where the episode starts in it."""
    return mode_history(cases, i)[1]


def mode_history(cases, i: int) -> tuple[int, str | None]:
    """:func:`mode_age` and :func:`mode_before` of ``cases[i]`` at once, what
    :func:`connect_problems` takes for a target from its recording."""
    age = mode_age(cases, i)
    j = i - age
    return age, (cases[j - 1].play_mode if j > 0 else None)


def lead_scene(target: Problem, lead: list[Problem]) -> Problem:
    """The target as the problem its decision is made on, for finding the nearest case to
    it: its body sense with the see of its lead (:func:`see_lead`); the target itself
    without a lead."""
    if not lead or target.scene.objects is not None:
        return target
    return attrs.evolve(target, scene=attrs.evolve(target.scene, objects=lead[0].scene.objects))


def case_problems(cases, role: str = "target", after: Case | None = None) -> list[Problem]:
    """Cases as consecutive problems (:func:`case_problem`, each after the one before)."""
    out = []
    for c in cases:
        out.append(case_problem(c, role, after))
        after = c
    return out


# A pure memo: a campaign makes a header for each of thousands of trials of one game, whose
# setup (every parameter of the game, kilobytes of JSON) is the same text each time. The
# dict it gives is shared by those headers: read, never changed.
@functools.lru_cache(maxsize=16)
def _game(text: str) -> dict:
    return json.loads(text)


def episode_header(seq_id: str, episode: Episode, made_by: str, extra=(), **kw) -> SequenceHeader:
    """The header of a sequence made from ``episode``: its observed player, and the game's
    setup (``extra["game"]``) when the episode recorded it."""
    if episode.game is not None:
        extra = (*extra, ("game", _game(episode.game)))
    return SequenceHeader(
        seq_id,
        made_by=made_by,
        team=episode.team,
        side=episode.side,
        unum=episode.unum,
        version=episode.version,
        extra=tuple(extra),
        **kw,
    )


def episode_stretch(
    case_base: CaseBase,
    episode_id: str,
    t_from: int,
    t_to: int,
    order: str = "original",
    seed: int = 0,
    cut: int = 0,
    every: int | None = None,
    connect: bool = False,
    alpha: float = 0.05,
    seq_id: str | None = None,
    context: int = 0,
    connector=None,
) -> Sequence:
    """The cases of ``episode_id`` with ``t_from <= time <= t_to`` as a sequence, after the
    ``context`` cases before them (role ``context``: a warm-up for the expert's world model,
    not scored).

    ``cut=K`` removes K cases out of every ``every`` (default 2K: the second half of each
    block), and ``connect`` bridges each gap with connecting problems (not scored: role
    ``connecting``). ``order`` is ``original``, ``random`` (seeded) or ``reverse``.
    ``connector``: how a gap is bridged (:func:`bridge_pairs`; Algorithm 1 by default)."""
    episode = case_base.episode(episode_id)
    cases = [c for c in episode.cases if t_from <= c.time <= t_to]
    if not cases:
        raise ValueError(f"episode {episode_id!r} has no case with {t_from} <= time <= {t_to}")
    before = episode.predecessors(cases[0].index, context)
    warm = case_problems(before, "context")
    if order not in ("original", "random", "reverse"):
        raise ValueError(f"order must be original, random or reverse, not {order!r}")
    if order != "original":
        earlier = episode.cases[: cases[0].index]
        prior = next((c.scene.objects for c in reversed(earlier) if c.scene.objects is not None), None)
        cases = seen_last(cases, prior)
    if order == "random":
        perm = np.random.default_rng(seed).permutation(len(cases))
        cases = [cases[i] for i in perm]
    elif order == "reverse":
        cases = cases[::-1]
    if cut > 0:
        problems = _cut_problems(cases, before, cut, every, connect, alpha, episode, connector)
    else:
        problems = case_problems(cases, after=before[-1] if before else None)
    problems = warm + problems
    name = seq_id or f"{episode_id}:{t_from}-{t_to}:{order}" + (f":cut{cut}" if cut else "") + (
        ":connect" if connect else ""
    )
    return Sequence(
        episode_header(
            name,
            episode,
            "sequence",
            alpha=alpha if connect else None,
            extra=(
                ("order", order),
                ("seed", seed),
                ("cut", cut),
                ("every", every or (2 * cut if cut else 0)),
            ),
        ),
        tuple(problems),
    )


def _cut_problems(cases, before, cut, every, connect, alpha, episode, connector) -> list[Problem]:
    """``cases`` with ``cut`` of every ``every`` (default 2 * cut) removed, each gap bridged
    when ``connect`` (the world walk from the last kept case before the gap with a see)."""
    block = every or 2 * cut
    if not 0 < cut < block:
        raise ValueError(f"cut must be between 1 and every-1 ({block - 1}), not {cut}")
    kept = [c for i, c in enumerate(cases) if i % block < block - cut]
    gaps = [i for i in range(1, len(kept)) if connect and kept[i - 1].index + 1 != kept[i].index]
    bridges = {}
    if gaps:
        probs = [case_problem(c) for c in kept]
        seen = [i - 1 for i in gaps]
        if connector is not None:
            for k, i in enumerate(gaps):
                j = i - 1
                while j > 0 and kept[j].scene.objects is None:
                    j -= 1
                seen[k] = j
        made = bridge_pairs(
            [(probs[j], probs[i]) for j, i in zip(seen, gaps, strict=True)],
            alpha,
            team=episode.team,
            connector=connector,
            cycles=[kept[i].index - kept[j].index for j, i in zip(seen, gaps, strict=True)],
        )
        bridges = dict(zip(gaps, made, strict=True))
    in_order = all(a.index < b.index for a, b in zip(kept, kept[1:], strict=False))
    problems: list[Problem] = []
    for i, c in enumerate(kept):
        problems += bridges.get(i, [])
        previous = kept[i - 1] if i else (before[-1] if before else None)
        problems.append(case_problem(c, after=previous, cut=in_order))
    return problems


def loop_options(connector) -> dict:
    """A closed-loop connector's options as a sequence header names them: its tolerance for
    showing the target from the loop's observer (``loop_target``) and how far it pulls the
    observer towards the plan (``loop_pull``); nothing where it has none."""
    out = {}
    for key in ("loop_target", "loop_pull"):
        value = getattr(connector, key, None)
        if value is not None:
            out[key] = float(value)
    return out


def method_of(connector) -> str:
    """What a sequence header names a connector: ``stimulus`` for Algorithm 1 (None), else
    the connector's ``method`` (``world`` where it says none)."""
    return "stimulus" if connector is None else getattr(connector, "method", "world")


def bridge_pairs(
    pairs: list[tuple[Problem, Problem]],
    alpha: float,
    *,
    team=None,
    mode: str = "absolute",
    connector=None,
    cycles: list[int | None] | None = None,
) -> list[list[Problem]]:
    """The connecting problems (role ``connecting``, without the end) of each (start, end):
    Algorithm 1 for all at once (:func:`connect_many`), or ``connector(start, end, alpha)``
    for each (``fakeserver.bridge.world.connect_world``: the world walked), which may answer
    None (it cannot localise a problem): Algorithm 1 bridges that one. ``cycles``: how many
    cycles passed from each start to its end where that is known (both of one episode),
    for a connector that takes them (``--method runin``); where they are known and both
    problems have one time, the steps keep the wire time standing, as the recorded clock
    stood (an offside's or a goal's stoppage)."""
    out: list[list[Problem] | None] = [None] * len(pairs)
    if connector is not None:
        for k, (a, b) in enumerate(pairs):
            c = None if cycles is None else cycles[k]
            out[k] = connector(a, b, alpha) if c is None else connector(a, b, alpha, cycles=c)
    rest = [k for k, x in enumerate(out) if x is None]
    if rest:
        table = SceneTable.of([q for k in rest for q in pairs[k]])
        idx = np.arange(2 * len(rest)).reshape(-1, 2)
        teams = team if not isinstance(team, list) else [team[k] for k in rest]
        for k, bridge in zip(rest, connect_many(table, idx, alpha, mode=mode, team=teams), strict=True):
            out[k] = bridge.problems(role="connecting")[:-1]
    if cycles is not None:
        for k, (a, b) in enumerate(pairs):
            if cycles[k] is not None and cycles[k] > 0 and a.time == b.time:
                # one episode's two cases of one time: the recorded clock stood still from
                # the start to the end, so it does through the steps that stand for them
                out[k] = [attrs.evolve(q, clock_stopped=True) for q in out[k]]
    return out


def connect_problem(
    index: CaseIndex,
    target: Problem,
    target_id: str,
    alpha: float = 0.05,
    context: int = 0,
    mode: str = "absolute",
    team: str | None = None,
) -> Sequence:
    """One problem of :func:`connect_problems`."""
    return connect_problems(index, [(target_id, target)], alpha, context, mode, team)[0]


def connect_problems(
    index: CaseIndex,
    targets,
    alpha: float = 0.05,
    context: int = 0,
    mode: str = "absolute",
    team: str | None = None,
    connector=None,
    leads=None,
    players=None,
    mode_ages=None,
    modes_before=None,
) -> list[Sequence]:
    """For each (id, problem of interest) in ``targets``, walk from the most similar known
    case to it: the case's ``context`` predecessors (warm-up, role ``context``), the case
    itself (``context``), the connecting problems (``connecting``) and the target
    (``target``). All the connections are computed in one :func:`connect_many`.

    ``leads``: for each target, the problems its decision is made on where it has no see of
    its own (:func:`see_lead`: its player's last see and the see-less cycles since, in
    order; empty for none). The connection then ends in the see's cycle, the lead runs on,
    clock going, to the target (role ``connecting``: shown, not scored), and the nearest
    case is the one nearest the target with that see (:func:`lead_scene`).

    ``players``: for each target, the episode of the player who faced it (a secondary case
    base's): the header names that player and its game (``--as-observed`` places the expert
    there, in its role), not the nearest case's; None: the nearest case's.

    ``mode_ages``: for each target, how many cycles its play mode had been in force before
    it (:func:`mode_age`; None for a target where that is not known). Where the target's
    mode is not the nearest case's, the connecting steps then keep the nearest case's mode
    up to that many cycles before the target, so that the referee announces the new mode
    as long before it as in the game (an agent that acts on the announcement, a move after a
    goal, does so at the target, not some steps before it and otherwise after). Without
    ``mode_ages`` every connecting step has the target's mode. ``modes_before``: for each
    target, the mode its own came after in its recording (:func:`mode_before`; None: not
    known): the earlier steps carry that one instead of the nearest case's, so that a
    target in the first cycles of a half's before_kick_off is connected to from play, as
    the game came to it, also from a nearest case in before_kick_off."""
    if not len(index):
        raise ValueError("the case base is empty")
    targets = list(targets)
    leads = [[] for _ in targets] if leads is None else [list(x or ()) for x in leads]
    if len(leads) != len(targets):
        raise ValueError(f"{len(leads)} leads for {len(targets)} targets")
    # a case base that is not empty always has a nearest case
    found = [
        index.nearest(lead_scene(target, lead).scene, team, k=1)[0]
        for (_tid, target), lead in zip(targets, leads, strict=True)
    ]
    episodes = [index.case_base.episode(m.case.episode) for m in found]
    starts = [case_problem(m.case, "context") for m in found]
    ends = [lead[0] if lead else t for (_tid, t), lead in zip(targets, leads, strict=True)]
    bridges = bridge_pairs(
        list(zip(starts, ends, strict=True)),
        alpha,
        team=[team or e.team for e in episodes],
        mode=mode,
        connector=connector,
    )
    out = []
    if players is not None and len(players) != len(targets):
        raise ValueError(f"{len(players)} players for {len(targets)} targets")
    if mode_ages is not None and len(mode_ages) != len(targets):
        raise ValueError(f"{len(mode_ages)} mode ages for {len(targets)} targets")
    if modes_before is not None and len(modes_before) != len(targets):
        raise ValueError(f"{len(modes_before)} modes before for {len(targets)} targets")
    for k, ((target_id, target), match, episode, start, bridge, lead) in enumerate(
        zip(targets, found, episodes, starts, bridges, leads, strict=True)
    ):
        source = match.case
        warm = case_problems(episode.predecessors(source.index, context), "context")
        shown = [attrs.evolve(q, role="connecting") for q in lead]
        age = None if mode_ages is None else mode_ages[k]
        earlier = (None if modes_before is None else modes_before[k]) or start.play_mode
        if age is not None and earlier != target.play_mode:
            # step j of the bridge is len(bridge) - j + len(shown) cycles before the target
            before = len(bridge) + len(shown)
            bridge = [q if before - j <= age else attrs.evolve(q, play_mode=earlier) for j, q in enumerate(bridge)]
        problems = [*warm, start, *bridge, *shown, attrs.evolve(target, role="target")]
        out.append(
            Sequence(
                episode_header(
                    f"connect:{target_id}",
                    episode if players is None or players[k] is None else players[k],
                    "connect",
                    alpha=alpha,
                    source_case=source.key,
                    target=target_id,
                    extra=(
                        ("similarity", match.similarity),
                        ("mode", mode),
                        ("method", method_of(connector)),
                        ("context", context),
                        *((("lead", len(lead)),) if lead else ()),
                        *loop_options(connector).items(),
                    ),
                ),
                tuple(problems),
            )
        )
    return out
