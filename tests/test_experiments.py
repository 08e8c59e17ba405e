"""The paper's experiments (``sequences.experiments.designs``, ``fakeserver experiment``): the designs
follow the paper's protocol, shards split a campaign exactly, scoring picks the whole
presentations, and end to end with stub experts the figures are what their policies must
give: the memory stub original > with connecting > without > random, the reactive stub the
same in all; every answer equal to the policy's own on the same problems in the same order."""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from expert_adapters.simulation import observed_case_base
from fakeserver.commands.demo import replay_offline, run_demo
from fakeserver.commands.engine import ExpertSettings
from fakeserver.commands.experiment import run_campaign
from sequences.cases.case import CaseBase, Episode, write_casebase
from sequences.cases.caselog import (
    CaseLogContents,
    CaseRecord,
    ClientRef,
    SequenceEndRecord,
    read_caselog,
)
from sequences.cases.problem import Action, Problem
from sequences.cases.scene import Scene, SeenObject
from sequences.cases.seqfile import read_headers
from sequences.experiments import designs as X


@pytest.fixture(scope="module")
def cb():
    return observed_case_base("memory", episodes=2, cycles=300, seed=0)


# ----------------------------------------------------------------------------- designs


def test_connecting_follows_the_paper_protocol(cb):
    trials = X.connecting_trials(cb, runs=3, per_run=30, seed=4)
    assert Counter((t.condition, t.run) for t in trials) == {
        (c, r): 30 for c in ("with", "without") for r in range(3)
    }
    by_unit = {}
    for t in trials:
        by_unit.setdefault(t.id.rsplit("/", 1)[0], {})[t.condition] = t
    assert len(by_unit) == 90
    for pair in by_unit.values():
        w, wo = pair["with"].sequence, pair["without"].sequence
        extra = dict(wo.header.extra)
        k = extra["removed"]
        assert 1 <= k <= 10
        # without: the 20 cases ending at the target, k of those just before it removed
        assert len(wo) == 20 - k
        assert [p.role for p in wo.problems] == ["context"] * (19 - k) + ["target"]
        real = [p for p in w.problems if p.role != "connecting"]
        assert real == list(wo.problems)  # with: the same real cases ...
        steps = [p for p in w.problems if p.role == "connecting"]
        assert (
            w.problems[: 19 - k] == wo.problems[:-1]
        )  # ... the gap bridged just before the target
        assert len(steps) == dict(w.header.extra)["connecting"] and all(
            p.answer is None for p in steps
        )
        assert w.header.alpha == 0.05 and wo.header.alpha is None
        assert wo.header.target == w.header.target
        # the target is the case the header names, the kept ones its episode predecessors
        ep, idx = wo.header.target.rsplit(":", 1)
        cases = cb.episode(ep).cases
        assert wo.problems[-1].scene == cases[int(idx)].scene
        assert [p.scene for p in wo.problems[:-1]] == [
            c.scene for c in cases[int(idx) - 19 : int(idx) - k]
        ]


def test_the_connecting_control_is_the_same_target_after_its_whole_window(cb):
    plain = X.connecting_trials(cb, runs=2, per_run=12, seed=4)
    trials = X.connecting_trials(cb, runs=2, per_run=12, seed=4, control=True)
    # the same picks, the same with and without, and a third condition beside them
    assert {t.id: t.sequence for t in trials if t.condition != "whole"} == {t.id: t.sequence for t in plain}
    assert Counter(t.condition for t in trials) == {"with": 24, "without": 24, "whole": 24}
    units = {}
    for t in trials:
        units.setdefault(t.id.rsplit("/", 1)[0], {})[t.condition] = t.sequence
    for u in units.values():
        whole, wo = u["whole"], u["without"]
        assert whole.header.target == wo.header.target and whole.header.alpha is None
        ep, idx = whole.header.target.rsplit(":", 1)
        cases = cb.episode(ep).cases[int(idx) - 19 : int(idx) + 1]
        assert [p.scene for p in whole.problems] == [c.scene for c in cases]  # none removed
        assert [p.role for p in whole.problems] == ["context"] * 19 + ["target"]
        assert whole.problems[-1].scene == wo.problems[-1].scene
    # a shard keeps a pick's three trials together
    parts = [X.shard(trials, k, 3) for k in (1, 2, 3)]
    for part in parts:
        got = Counter(t.id.rsplit("/", 1)[0] for t in part)
        assert set(got.values()) == {3}


@given(n=st.integers(1, 2000), data=st.data())
@settings(max_examples=60, deadline=None)
def test_a_share_has_its_wilson_interval(n, data):
    """Checked against scipy's (binomtest(...).proportion_ci(method="wilson"))."""
    from scipy.stats import binomtest

    from sequences.experiments.shares import wilson

    k = data.draw(st.integers(0, n))
    ref = binomtest(k, n).proportion_ci(method="wilson")
    lo, hi = wilson(k, n)
    assert lo == pytest.approx(ref.low, abs=1e-7) and hi == pytest.approx(ref.high, abs=1e-7)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    assert wilson(0, 0) is None


def test_recovered_is_the_share_of_the_gap_with_a_bootstrap_interval():
    from sequences.experiments.recovery import recovered

    with_, without, whole = {"0": 0.8, "1": 0.7, "2": 0.75}, {"0": 0.6, "1": 0.5, "2": 0.55}, {"0": 1.0, "1": 0.9, "2": 0.95}
    r = recovered(with_, without, whole)
    assert r["recovered"] == pytest.approx(0.5) and r["gap"] == pytest.approx(0.4)
    assert r["gained"] == pytest.approx(0.2) and r["runs"] == 3
    assert r["low"] <= 0.5 <= r["high"] and r["low"] < r["high"]
    assert recovered(with_, without, whole) == r  # seeded
    # the ceiling reached, and no better than the jump
    assert recovered(whole, without, whole)["recovered"] == pytest.approx(1.0)
    assert recovered(without, without, whole)["recovered"] == pytest.approx(0.0)
    # no gap: no ratio; no common run: nothing
    assert recovered(with_, without, without)["recovered"] is None
    assert recovered({"0": 1.0}, {"1": 1.0}, {"2": 1.0}) is None
    assert recovered({"0": 0.7}, {"0": 0.5}, {"0": 0.9})["low"] is None  # one run: no interval


def test_connecting_every_scores_all_real_cases(cb):
    t = X.connecting_trials(cb, runs=1, per_run=2, seed=1, score="every")[0]
    assert {p.role for p in t.sequence.problems if p.answer is not None} == {"target"}


def test_designs_are_seeded(cb):
    a = X.connecting_trials(cb, runs=2, per_run=10, seed=7)
    b = X.connecting_trials(cb, runs=2, per_run=10, seed=7)
    c = X.connecting_trials(cb, runs=2, per_run=10, seed=8)
    assert [t.sequence for t in a] == [t.sequence for t in b]
    assert [t.sequence for t in a] != [t.sequence for t in c]


def test_ordering_presents_each_episode_whole_in_both_orders(cb):
    trials = X.ordering_trials(cb, runs=2, seed=0)
    assert len(trials) == 2 * 2 * len(cb.episodes)
    for t in trials:
        e = cb.episode(t.id.split("/")[2])
        scenes = [p.scene for p in t.sequence.problems]
        if t.condition == "original":
            assert scenes == [c.scene for c in e.cases]
        else:
            assert sorted(map(repr, scenes)) == sorted(repr(c.scene) for c in e.cases)
            assert scenes != [c.scene for c in e.cases]
        assert all(p.role == "target" and p.answer is not None for p in t.sequence.problems)
    r0 = [t for t in trials if t.condition == "random" and t.run == 0]
    r1 = [t for t in trials if t.condition == "random" and t.run == 1]
    assert [t.sequence.problems for t in r0] != [t.sequence.problems for t in r1]


def test_random_order_shows_a_case_without_a_see_with_its_players_last(data_dir):
    """Krislet sees every 150 ms, so a third of its cycles have no see: in the original
    order the agent still has the last one, and shuffled the case keeps it."""
    from fakeserver.bridge.importer import import_trace
    from sequences.connecting.build import episode_stretch

    episode, _ = import_trace(data_dir / "krislet_small_1.lsf")
    last, had = None, {}
    for c in episode.cases:
        last = c.scene.objects if c.scene.objects is not None else last
        had[c.index] = last
    assert sum(c.scene.objects is None for c in episode.cases) > 50
    trials = X.ordering_trials(CaseBase((episode,)), runs=1, seed=0)
    shuffled = next(t for t in trials if t.condition == "random")
    shown = dict(shuffled.sequence.header.extra)["cases"]
    assert sorted(shown) == [c.index for c in episode.cases] and shown != sorted(shown)
    assert [p.scene.objects for p in shuffled.sequence.problems] == [had[i] for i in shown]
    original = next(t for t in trials if t.condition == "original")
    assert [p.scene for p in original.sequence.problems] == [c.scene for c in episode.cases]
    # the same in fakeserver sequence's shuffled stretches, from the see before the stretch
    seq = episode_stretch(CaseBase((episode,)), episode.id, 100, 3000, order="random")
    times = {c.time: c.index for c in episode.cases}
    assert all(p.scene.objects == had[times[p.time]] for p in seq.problems)


def test_order_agreement_compares_each_problem_across_the_orders(cb):
    from sequences.experiments.agreement import order_agreement

    trials = X.ordering_trials(cb, runs=2, seed=0)
    headers = {t.id: t.sequence.header for t in trials}

    def answers(policy):
        out = []
        for t in trials:
            cases = dict(t.sequence.header.extra)["cases"]
            for step, p in enumerate(t.sequence.problems):
                answered = policy(t, cases[step], step, p)
                out.append(X.Answer(t.id, "ordering", t.condition, t.run, step, p.answer.name, answered))
        return out

    n = sum(len(t.sequence.problems) for t in trials if t.condition == "original")
    # an answer that is a function of the problem alone: alike in both orders
    a = order_agreement(answers(lambda t, i, step, p: p.answer.name), headers)
    assert a["alike"] == a["of"] == n and a["share"] == 1.0 and a["differ"] == []
    assert set(a["runs"]) == {"0", "1"}
    # case 7 of each episode answered otherwise in random order: two differences a run
    a = order_agreement(
        answers(lambda t, i, step, p: "tackle" if t.condition == "random" and i == 7 else p.answer.name),
        headers,
    )
    assert a["of"] - a["alike"] == 2 * len(cb.episodes)
    assert {d["random"] for d in a["differ"]} == {"tackle"}
    # an answer that follows the step, not the problem, differs where the orders do
    a = order_agreement(answers(lambda t, i, step, p: "dash" if step % 2 else "turn"), headers)
    assert 0.3 < a["share"] < 0.7


def test_depth_gives_each_target_every_context(cb):
    trials = X.depth_trials(cb, targets=5, depths=(0, 2, 8), seed=3)
    assert Counter(t.condition for t in trials) == {"d0": 5, "d2": 5, "d8": 5}
    for t in trials:
        d = dict(t.sequence.header.extra)["depth"]
        assert [p.role for p in t.sequence.problems] == ["context"] * d + ["target"]


def test_mining_against_as_many_at_random(cb):
    primary = CaseBase(cb.episodes[:1])
    secondary = CaseBase(cb.episodes[1:])
    trials = X.mining_trials(primary, secondary, rare="kick", seed=0, limit=12)
    by = Counter(t.condition for t in trials)
    assert by == {"mined": 12, "random": 12}
    for t in trials:
        target = t.sequence.problems[-1]
        assert target.role == "target"
        if t.condition == "mined":
            assert target.answer.name == "kick"
    with pytest.raises(ValueError, match="no 'catch' case"):
        X.mining_trials(primary, secondary, rare="catch")


def _blinded(e):
    """The episode with every other cycle without a see, as in normal view on synch see."""
    import attrs

    blind = tuple(c if c.index % 2 else attrs.evolve(c, scene=attrs.evolve(c.scene, objects=None)) for c in e.cases)
    return attrs.evolve(e, cases=blind)


def test_mining_can_show_a_seeless_case_after_its_players_last_see(cb):
    primary = CaseBase(cb.episodes[:1])
    blind = _blinded(cb.episodes[1])
    secondary = CaseBase((blind,))
    plain = X.mining_trials(primary, secondary, rare="kick", seed=0, limit=20)
    shown = X.mining_trials(primary, secondary, rare="kick", seed=0, limit=20, last_see=True)
    assert [t.id for t in plain] == [t.id for t in shown]  # the same picks
    seeless = 0
    for a, b in zip(plain, shown, strict=True):
        target_a, *before_b = a.sequence.problems[-1], *b.sequence.problems[:-1]
        target_b = b.sequence.problems[-1]
        assert target_b == target_a  # the target is scored as it was recorded
        idx = int(a.sequence.header.target.rsplit(":", 1)[1])
        if target_a.scene.objects is None:
            seeless += 1
            # the see it is decided on, in its own cycle, just before it, not scored
            see = before_b[-1]
            assert see.role == "connecting" and see.time == blind.cases[idx - 1].time
            assert see.scene == blind.cases[idx - 1].scene
            assert dict(b.sequence.header.extra)["lead"] == 1
        else:
            assert b.sequence == a.sequence
    assert seeless >= 5


def test_connecting_ends_in_the_see_a_seeless_target_is_decided_on(cb):
    blind = CaseBase((_blinded(cb.episodes[0]), _blinded(cb.episodes[1])))
    plain = X.connecting_trials(blind, runs=1, per_run=40, seed=3, control=True)
    lead = X.connecting_trials(blind, runs=1, per_run=40, seed=3, control=True, last_see=True)
    assert [t.id for t in plain] == [t.id for t in lead]  # the same picks, the same order
    changed = 0
    for a, b in zip(plain, lead, strict=True):
        extra = dict(b.sequence.header.extra)
        pa, pb = a.sequence.problems, b.sequence.problems
        assert pb[-1] == pa[-1] and pb[-1].role == "target"  # scored as before
        if b.condition == "whole" or "lead" not in extra:
            assert pb == pa  # the control has the see already; a target with its own see
            continue
        changed += 1
        assert extra["lead"] == 1  # a see every other cycle: the one just before
        assert pa[-1].scene.objects is None
        see = pb[-2]
        assert see.role == "connecting" and see.scene.objects is not None
        assert see.time == pa[-1].time - 1  # the see's own cycle, the clock going on
        if b.condition == "without":  # the jump lands on the see
            assert pb[:-2] == pa[:-1]
    assert changed >= 20
    # a see kept before the gap is shown in its cycle already: nothing changes there
    kept = [t for t in lead if t.condition == "without" and "lead" not in dict(t.sequence.header.extra)]
    assert all(
        t.sequence.problems[-1].scene.objects is not None
        or t.sequence.problems[-2].scene.objects is not None
        for t in kept
    )


def test_mining_can_place_the_expert_as_the_player_who_faced_each_problem(cb):
    import attrs

    primary = CaseBase(cb.episodes[:1])
    other = attrs.evolve(cb.episodes[1], unum=9, side="r", team="Other")
    secondary = CaseBase((other,))
    plain = X.mining_trials(primary, secondary, rare="kick", seed=0, limit=10)
    faced = X.mining_trials(primary, secondary, rare="kick", seed=0, limit=10, as_faced=True)
    assert [t.id for t in plain] == [t.id for t in faced]
    for a, b in zip(plain, faced, strict=True):
        assert a.sequence.problems == b.sequence.problems  # the same problems
        first = cb.episodes[0]
        assert (a.sequence.header.unum, a.sequence.header.side) == (first.unum, first.side)  # the nearest case's
        assert (b.sequence.header.unum, b.sequence.header.side, b.sequence.header.team) == (9, "r", "Other")


def test_mining_s_control_shows_each_problem_after_its_own_history(cb):
    primary = CaseBase(cb.episodes[:1])
    secondary = CaseBase(cb.episodes[1:])
    trials = X.mining_trials(primary, secondary, rare="kick", seed=0, limit=8, context=5, own_history=True)
    assert {t.condition for t in trials} == {"mined", "random"} and len(trials) == 16
    e = secondary.episodes[0]
    for t in trials:
        *before, target = t.sequence.problems
        index = int(t.sequence.header.target.rsplit(":", 1)[1])
        assert [p.scene for p in before] == [c.scene for c in e.predecessors(index, 5)]
        assert target.scene == e.cases[index].scene and target.role == "target"
        assert t.sequence.header.unum == e.unum  # as the player who faced it
        if t.condition == "mined":
            assert target.answer.name == "kick"


def test_the_closed_loops_options_reach_every_trials_header(cb):
    from fakeserver.bridge.connecting import connector_for

    closed = connector_for("closed", cb, loop_target=0.5, loop_pull=1.0)
    conn = X.connecting_trials(cb, runs=1, per_run=3, seed=1, connector=closed)
    mine = X.mining_trials(CaseBase(cb.episodes[:1]), CaseBase(cb.episodes[1:]), limit=3, connector=closed)
    for t in conn + mine:
        extra = dict(t.sequence.header.extra)
        assert (extra["loop_target"], extra["loop_pull"], extra["method"]) == (0.5, 1.0, "closed"), t.id
    with pytest.raises(ValueError, match="closed method"):
        connector_for("runin", cb, loop_pull=0.5)


def test_a_problems_file_carries_the_lead_and_connect_uses_it(cb, tmp_path, capsys):
    from fakeserver.commands.cli import main as cli
    from sequences.active.mining import mine, read_problems, write_problems
    from sequences.cases.seqfile import SequenceFileError, read_sequences

    primary = CaseBase(cb.episodes[:1])
    blind = _blinded(cb.episodes[1])
    secondary = CaseBase((blind,))
    found = mine(primary, secondary, threshold=0.0, rare_below=0.5)
    path = tmp_path / "problems.jsonl"
    write_problems(path, found, secondary, {})
    read = read_problems(path)
    with_lead = [(pid, p, rec) for pid, p, rec in read if rec.get("lead")]
    assert with_lead and all(p.scene.objects is None for _pid, p, _rec in with_lead)
    # the episode's first case has no see before it
    assert all(p.scene.objects is not None or rec["index"] == 0 for _pid, p, rec in read if not rec.get("lead"))
    for _pid, p, rec in with_lead:
        (see,) = rec["lead"]
        assert see.scene.objects is not None and see.time == p.time - 1 and see.role == "connecting"
    write_casebase(tmp_path / "cb.jsonl", primary)
    for flag, lead in (([], 0), (["--last-see"], 1)):
        out = tmp_path / f"seq{lead}.jsonl"
        argv = ["connect", "--case-base", str(tmp_path / "cb.jsonl"), "--problems", str(path), "-o", str(out)]
        assert cli(argv + flag) == 0
        by_id = {s.header.target: s for s in read_sequences(out)}
        for pid, p, rec in with_lead:
            seq = by_id[pid]
            assert seq.problems[-1].scene == p.scene
            if lead:  # the connection ends in the see, which comes just before the target
                assert seq.problems[-2].scene == rec["lead"][0].scene
                assert dict(seq.header.extra)["lead"] == 1
            else:
                assert seq.problems[-2].scene != rec["lead"][0].scene
    # a bad lead is one error naming the file, the line and the field
    lines = path.read_text().splitlines()
    k = next(i for i, line in enumerate(lines) if '"lead"' in line)
    rec = json.loads(lines[k])
    rec["lead"][0]["step"] = 5
    lines[k] = json.dumps(rec)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(SequenceFileError, match=rf"problems.jsonl.*{k + 1}.*lead\[0\]\.step"):
        read_problems(path)


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**16))
def test_shards_are_disjoint_and_make_the_whole(n, seed):
    cb = observed_case_base("memory", episodes=1, cycles=60, seed=0)
    trials = X.depth_trials(cb, targets=7, depths=(0, 3), seed=seed)
    parts = [X.shard(trials, k, n) for k in range(1, n + 1)]
    ids = [t.id for part in parts for t in part]
    assert sorted(ids) == sorted(t.id for t in trials)  # disjoint, and together the whole
    for part in parts:  # a target's depths stay together
        units = Counter(t.id.rsplit("/", 1)[0] for t in part)
        assert set(units.values()) <= {2}


@pytest.mark.parametrize("text", ["0/3", "4/3", "3", "a/b", "2/"])
def test_bad_shards_are_refused(text):
    with pytest.raises(ValueError, match="K/N"):
        X.parse_shard(text)


# ----------------------------------------------------------------------------- scoring


def test_mean_interval_is_students_t():
    m = X.mean_interval([0.5, 0.6, 0.7])
    half = 4.302652729911275 * 0.1 / math.sqrt(3)  # t(0.975, 2) * sd / sqrt(n)
    assert m["mean"] == pytest.approx(0.6)
    assert m["low"] == pytest.approx(0.6 - half) and m["high"] == pytest.approx(0.6 + half)
    assert X.mean_interval([0.4])["low"] is None
    assert X.mean_interval([0.99, 1.0, 0.2])["high"] == 1.0  # an F is at most 1


def _record(seq, feed, step, role, known, answered):
    return CaseRecord(
        seq,
        feed,
        step,
        role,
        1,
        1,
        ClientRef("T", 1),
        Problem(Scene(())),
        Action(*answered),
        answer=Action(*known),
    )


def test_scoring_takes_the_last_whole_presentation():
    from sequences.cases.problem import SequenceHeader

    h = SequenceHeader(
        "x", extra=(("experiment", "ordering"), ("condition", "original"), ("run", 0))
    )
    end = lambda feed, ok: SequenceEndRecord("x", feed, ok, 2, 2, ClientRef("T", 1))  # noqa: E731
    dash, turn = ("dash", (50.0,)), ("turn", (10.0,))
    first = CaseLogContents(
        (_record("x", 1, 0, "target", dash, turn), _record("x", 1, 1, "target", turn, turn)),
        (end(1, False),),
    )
    second = CaseLogContents(
        (_record("x", 2, 0, "context", dash, turn), _record("x", 2, 1, "target", dash, dash)),
        (end(2, True),),
    )
    answers, unfinished = X.answers_from_caselog([first, second], {"x": h})
    assert [(a.step, a.known, a.answered) for a in answers] == [(1, "dash", "dash")]
    assert unfinished == {"x": 1}
    assert X.answered_ids([first]) == set() and X.answered_ids([first, second]) == {"x"}


def test_score_over_the_paper_actions_and_every_action():
    a = lambda run, k, ans: X.Answer("t", "connecting", "with", run, 0, k, ans)  # noqa: E731
    answers = [
        a(0, "dash", "dash"),
        a(0, "turn", "turn"),
        a(0, "none", "dash"),
        a(1, "dash", "turn"),
        a(1, "turn", "turn"),
    ]
    s = X.score(answers, rare="kick")["connecting/with"]
    # run 0: dash P 1/2 R 1 F 2/3, turn 1 -> paper F 5/6; none F 0 -> every action 5/9
    assert s["runs"]["0"]["paper_f"] == pytest.approx(5 / 6)
    assert s["runs"]["0"]["all_f"] == pytest.approx(5 / 9)
    # run 1: dash P 0 -> F 0, turn P 1/2 R 1 F 2/3
    assert s["runs"]["1"]["paper_f"] == pytest.approx(1 / 3)
    assert s["paper_f"]["mean"] == pytest.approx((5 / 6 + 1 / 3) / 2)
    assert s["paper"] == 0.80
    assert s["rare"] == {"action": "kick", "answered": 0, "of": 5, "interval": (0.0, pytest.approx(0.4345, abs=1e-4))}


def test_hidden_state_finds_the_same_scene_answered_otherwise():
    ball = SeenObject("ball", dist=5.0, dir=10.0)
    flag = SeenObject("flag", ("c",), dist=20.0, dir=-5.0)
    other = SeenObject("flag", ("r", "t"), dist=40.0, dir=25.0)
    scenes = [Scene((flag, ball)), Scene((flag, ball)), Scene((other,)), Scene((flag, ball))]
    acts = [
        Action("dash", (50.0,)),
        Action("turn", (30.0,)),
        Action("dash", (50.0,)),
        Action("dash", (50.0,)),
    ]
    from sequences.cases.case import Case

    e = Episode(
        "e", tuple(Case(s, a, t, "e", t) for t, (s, a) in enumerate(zip(scenes, acts, strict=True)))
    )
    pairs = X.hidden_state(CaseBase((e,)), bound=0.9)
    assert {(p.a.index, p.b.index) for p in pairs} == {(0, 1), (1, 3)}
    assert all(p.similarity == pytest.approx(1.0) for p in pairs)


# ---------------------------------------------------------------------- end to end


def _expert(policy, **kw):
    kw = {"expert": f"stub-{policy}", "players": 1, "team": "Stub", "clock": "synch", "timeout": 120, **kw}
    return ExpertSettings(**kw)


def _design(name, cb_path, **kw):
    return {"experiment": name, "seed": 0, "case_base": str(cb_path), **kw}


def _paper_connecting(cb_path, per_run):
    """The connecting experiment at the paper's protocol (alpha 5%, 20 cases, 1-10 removed,
    the last scored), two runs of ``per_run`` trials."""
    return _design(
        "connecting", cb_path, runs=2, per_run=per_run, alpha=0.05, window=20, remove=[1, 10],
        score="last",
    )


@pytest.mark.slow
def test_the_demo_is_the_paper_in_miniature(tmp_path):
    out = io.StringIO()
    result = run_demo("memory", tmp_path, out=out)
    text = out.getvalue()
    assert result["exact"] == result["cases"] > 10_000, text
    original, with_, without, random_ = result["order"]
    assert original > with_ > without > random_, text
    assert "original > with connecting > without > random: yes" in text
    report = (tmp_path / "report.md").read_text()
    assert "| original order |" in report and "0.820" in report
    for png in ("f_conditions.png", "per_action.png"):
        assert (tmp_path / "plots" / png).stat().st_size > 5000
    data = json.loads((tmp_path / "report.json").read_text())
    assert set(data["scores"]) == {
        "ordering/original",
        "ordering/random",
        "connecting/with",
        "connecting/without",
    }
    # the connecting campaign's report names its misses; pictures of what they were shown
    # are drawn on request (experiment report --miss-plots N), not with every campaign
    misses = json.loads((tmp_path / "connecting" / "report.json").read_text())["misses"]
    assert misses and all(m["known"] != m["answered"] and "picture" not in m for m in misses)
    assert not (tmp_path / "connecting" / "plots" / "misses").exists()
    from fakeserver.commands.campaign_folders import report_command

    assert report_command(argparse.Namespace(campaign=str(tmp_path / "connecting"), miss_plots=2)) == 0
    misses = json.loads((tmp_path / "connecting" / "report.json").read_text())["misses"]
    assert sum("picture" in m for m in misses) == 2 and len(misses) >= 2
    text = (tmp_path / "connecting" / "report.md").read_text()
    for m in [m for m in misses if "picture" in m]:
        assert (
            f"({m['picture']})" in text
            and (tmp_path / "connecting" / m["picture"]).stat().st_size > 20_000
        )


@pytest.mark.slow
def test_reactive_stub_answers_the_same_in_every_condition(tmp_path):
    cb = observed_case_base("reactive", episodes=1, cycles=200, seed=1)
    write_casebase(tmp_path / "cb.jsonl", cb)
    f = {}
    for name, design in {
        "ordering": _design("ordering", tmp_path / "cb.jsonl", runs=2, max_cases=None),
        "connecting": _paper_connecting(tmp_path / "cb.jsonl", per_run=10),
        "depth": _design("depth", tmp_path / "cb.jsonl", runs=1, targets=6, depths=[0, 4]),
    }.items():
        data = run_campaign(
            design, cb, tmp_path / name, _expert("reactive"), progress=False, out=io.StringIO()
        )
        f.update({k: v["paper_f"]["mean"] for k, v in data["scores"].items()})
    assert len(f) == 6 and set(f.values()) == {1.0}, f
    agreement = json.loads((tmp_path / "ordering" / "report.json").read_text())["scores"]["ordering/random"]["order_agreement"]
    assert agreement["alike"] == agreement["of"] == 2 * len(cb.episodes[0].cases)
    assert "answered alike in original and in random order: **400 of 400 (1.000)**" in (tmp_path / "ordering" / "report.md").read_text()
    # the depth curve of a second expert beside it
    from fakeserver.commands.cli import main

    run_campaign(
        _design("depth", tmp_path / "cb.jsonl", runs=1, targets=6, depths=[0, 4]),
        cb,
        tmp_path / "depth-memory",
        _expert("memory"),
        progress=False,
        out=io.StringIO(),
    )
    assert (
        main(
            [
                "experiment",
                "compare",
                str(tmp_path / "depth"),
                str(tmp_path / "depth-memory"),
                "-o",
                str(tmp_path / "cmp"),
            ]
        )
        == 0
    )
    text = (tmp_path / "cmp" / "compare.md").read_text()
    assert "| stub-reactive | stub-memory |" in text and "| context 4 | 1.000 |" in text
    assert (tmp_path / "cmp" / "plots" / "depth.png").stat().st_size > 5000


@pytest.mark.slow
def test_a_connecting_campaign_reports_the_control_and_what_connecting_recovers(tmp_path):
    cb = observed_case_base("memory", episodes=1, cycles=300, seed=2)
    write_casebase(tmp_path / "cb.jsonl", cb)
    design = {**_paper_connecting(tmp_path / "cb.jsonl", per_run=15), "control": True}
    data = run_campaign(design, cb, tmp_path / "c", _expert("memory"), progress=False, out=io.StringIO())
    scores = data["scores"]
    assert {k: v["scored"] for k, v in scores.items()} == {
        "connecting/with": 30, "connecting/without": 30, "connecting/whole": 30,
    }  # fmt: skip
    mean = {c: scores[f"connecting/{c}"]["paper_f"]["mean"] for c in ("with", "without", "whole")}
    rec = scores["connecting/with"]["recovered"]["paper_f"]
    assert rec["gap"] == pytest.approx(mean["whole"] - mean["without"])
    if abs(rec["gap"]) > 1e-9:
        assert rec["recovered"] == pytest.approx((mean["with"] - mean["without"]) / rec["gap"])
    report = (tmp_path / "c" / "report.md").read_text()
    assert "| none removed (control) |" in report
    assert ("Connecting recovered" in report) == (rec["recovered"] is not None)
    # where the gap lies: every target in one class, each condition's share answered as known
    groups = scores["connecting/with"]["by_target"]
    assert sum(g["with"]["targets"] for g in groups.values()) == 30
    for g in groups.values():
        assert g["with"]["targets"] == g["without"]["targets"] == g["whole"]["targets"]
        assert g["gap_answers"] == g["whole"]["known"] - g["without"]["known"]
    assert "Where the gap lies" in report and next(iter(groups)) in report


def test_where_the_gap_lies_counts_each_class_of_target():
    from sequences.experiments.scoring import Answer, by_group

    def answers(cond, n, right, group):
        return [Answer(f"{cond}{i}", "connecting", cond, 0, 19, "dash", "dash" if i < right else "turn", group) for i in range(n)]

    got = by_group(
        answers("whole", 10, 9, "a") + answers("without", 10, 5, "a") + answers("with", 10, 7, "a")
        + answers("whole", 4, 4, "b") + answers("without", 4, 3, "b") + answers("with", 4, 3, "b")
        + answers("with", 3, 3, None)  # no class named: not counted
    )
    assert set(got) == {"a", "b"}
    assert got["a"]["gap_answers"] == 4 and got["a"]["recovered"] == pytest.approx(0.5)
    assert got["a"]["gap_share"] == pytest.approx(0.8) and got["b"]["gap_share"] == pytest.approx(0.2)
    assert got["b"]["recovered"] == 0.0 and got["a"]["with"]["agreement"] == pytest.approx(0.7)


@pytest.mark.slow
def test_mining_counts_the_rare_action(tmp_path):
    cb = observed_case_base("memory", episodes=2, cycles=300, seed=2)
    primary, secondary = CaseBase(cb.episodes[:1]), CaseBase(cb.episodes[1:])
    write_casebase(tmp_path / "p.jsonl", primary)
    design = _design(
        "mining", tmp_path / "p.jsonl", secondary="s", rare="kick", alpha=0.05, context=2, limit=15
    )
    data = run_campaign(
        design,
        primary,
        tmp_path / "m",
        _expert("memory"),
        secondary=secondary,
        progress=False,
        out=io.StringIO(),
    )
    mined, drawn = data["scores"]["mining/mined"]["rare"], data["scores"]["mining/random"]["rare"]
    assert mined["of"] == drawn["of"] == 15
    # the memory stub kicks what it is shown at its feet: the mined problems draw more kicks
    assert mined["answered"] > drawn["answered"]
    report = (tmp_path / "m" / "report.md").read_text()
    assert "| mined (rare action) |" in report
    # each share with its 95% (Wilson) interval, in the table and in a plot of its own
    from scipy.stats import binomtest

    for r in (mined, drawn):
        ref = binomtest(r["answered"], 15).proportion_ci(method="wilson")  # scipy's, not ours
        assert r["interval"] == pytest.approx([ref.low, ref.high], abs=1e-6)
        lo, hi = r["interval"]
        assert lo <= r["answered"] / 15 <= hi
        assert f"| {r['answered']} kick | 15 | {r['answered'] / 15:.3f} [{lo:.3f}, {hi:.3f}] |" in report
    assert "634 of 883 (0.718)" in report
    assert (tmp_path / "m" / "plots" / "rare.png").stat().st_size > 5000
    assert (
        replay_offline([tmp_path / "m"], "memory")[0]
        == replay_offline([tmp_path / "m"], "memory")[1]
    )


@pytest.mark.slow
def test_shards_merged_equal_the_whole_campaign(tmp_path):
    from fakeserver.commands.cli import main

    cb = observed_case_base("reactive", episodes=1, cycles=200, seed=3)
    write_casebase(tmp_path / "cb.jsonl", cb)
    common = [
        "experiment",
        "connecting",
        "--case-base",
        str(tmp_path / "cb.jsonl"),
        "--expert",
        "stub-reactive",
        "--runs",
        "2",
        "--per-run",
        "9",
        "--seed",
        "5",
    ]
    assert main([*common, "-o", str(tmp_path / "whole")]) == 0
    for k in (1, 2, 3):
        assert main([*common, "--shard", f"{k}/3", "-o", str(tmp_path / f"s{k}")]) == 0
    assert (
        main(
            [
                "experiment",
                "merge",
                *(str(tmp_path / f"s{k}") for k in (1, 2, 3)),
                "-o",
                str(tmp_path / "m"),
            ]
        )
        == 0
    )
    whole = json.loads((tmp_path / "whole" / "report.json").read_text())["scores"]
    merged = json.loads((tmp_path / "m" / "report.json").read_text())["scores"]
    for key in ("connecting/with", "connecting/without"):
        assert merged[key]["scored"] == whole[key]["scored"] == 18
        assert merged[key]["runs"] == whole[key]["runs"]
        assert merged[key]["pooled_all"] == whole[key]["pooled_all"]

    def ids(folder):
        return sorted(h.id for h in read_headers(folder / "sequences.jsonl"))

    assert sorted(ids(tmp_path / "s1") + ids(tmp_path / "s2") + ids(tmp_path / "s3")) == ids(
        tmp_path / "whole"
    )
    # a merge of shards of different campaigns, or with one missing, is refused or flagged
    assert (
        main(
            [
                "experiment",
                "merge",
                str(tmp_path / "s1"),
                str(tmp_path / "whole"),
                "-o",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
    assert (
        main(
            [
                "experiment",
                "merge",
                str(tmp_path / "s1"),
                str(tmp_path / "s2"),
                "-o",
                str(tmp_path / "y"),
            ]
        )
        == 1
    )


@pytest.mark.slow
def test_resume_presents_only_what_is_unanswered_and_dead_experts_come_back(tmp_path):
    cb = observed_case_base("memory", episodes=1, cycles=300, seed=4)
    write_casebase(tmp_path / "cb.jsonl", cb)
    design = _paper_connecting(tmp_path / "cb.jsonl", per_run=20)
    camp = tmp_path / "c"
    # an expert that exits every 0.15 s (a run presents for about 0.35 s on a fast day): restarted, its
    # unfinished sequence presented again
    dying = (
        f"{sys.executable} -m expert_adapters.stub --host {{host}} --port {{port}} --team {{team}} "
        "--policy memory --max-seconds 0.15"
    )
    data = run_campaign(
        design, cb, camp, _expert("memory", expert=dying), progress=False, out=io.StringIO()
    )
    pres = data["presentation"]
    assert pres["restarts"] >= 1 and pres["presented_again"] >= 1, pres
    assert pres["unanswered"] == [] and pres["unfinished"] == []
    assert (
        data["scores"]["connecting/with"]["scored"]
        == data["scores"]["connecting/without"]["scored"]
        == 40
    )
    report = (camp / "report.md").read_text()
    assert f"experts started again after exiting: {pres['restarts']}" in report
    # a campaign designed otherwise does not resume here
    with pytest.raises(ValueError, match="per_run"):
        run_campaign(
            {**design, "per_run": 21},
            cb,
            camp,
            _expert("memory"),
            resume=True,
            progress=False,
            out=io.StringIO(),
        )
    with pytest.raises(ValueError, match="holds a campaign already"):
        run_campaign(design, cb, camp, _expert("memory"), progress=False, out=io.StringIO())
    # lose the answers of some trials: resume presents those only, and the figures come back whole
    log = camp / "cases" / "attempt-1.jsonl"
    lines = log.read_text().splitlines()
    ends = [json.loads(x) for x in lines if '"sequence_end"' in x]
    drop = {e["sequence"] for e in ends[:5]}
    log.write_text(
        "\n".join(
            x for x in lines if not any(f'"sequence":"{d}"' in x.replace(" ", "") for d in drop)
        )
        + "\n"
    )
    out = io.StringIO()
    again = run_campaign(design, cb, camp, _expert("memory"), resume=True, progress=False, out=out)
    kept = len(X.answered_ids([read_caselog(log)]))
    assert f"resuming: {kept} trials answered, {len(drop)} to present" in out.getvalue()
    assert sorted((camp / "cases").glob("attempt-*.jsonl"))[-1].name == "attempt-2.jsonl"
    assert (
        again["scores"]["connecting/with"]["scored"]
        == again["scores"]["connecting/without"]["scored"]
        == 40
    )


def test_experiment_command_errors_are_one_line(tmp_path, capsys):
    from fakeserver.commands.cli import main

    def connecting(case_base, *more):
        return main(["experiment", "connecting", "--case-base", str(case_base), "--expert", "stub-memory", *more,
                     "-o", str(tmp_path / "c")])

    assert connecting(tmp_path / "none.jsonl") == 1
    assert "none.jsonl" in capsys.readouterr().err
    cb = observed_case_base("memory", episodes=1, cycles=15, seed=0)
    write_casebase(tmp_path / "cb.jsonl", cb)
    assert connecting(tmp_path / "cb.jsonl", "--shard", "4/3") == 2
    assert "K/N" in capsys.readouterr().err
    assert connecting(tmp_path / "cb.jsonl") == 1
    assert "no episode has 20 cases" in capsys.readouterr().err
    assert main(["experiment", "report", str(tmp_path)]) == 2


def test_hidden_state_command_lists_pairs(tmp_path, capsys):
    from fakeserver.commands.cli import main

    cb = observed_case_base("memory", episodes=1, cycles=300, seed=0)
    write_casebase(tmp_path / "cb.jsonl", cb)
    assert (
        main(
            [
                "experiment",
                "hidden-state",
                "--case-base",
                str(tmp_path / "cb.jsonl"),
                "--bound",
                "0.97",
                "--sample",
                "150",
                "-o",
                str(tmp_path / "h"),
            ]
        )
        == 0
    )
    data = json.loads((tmp_path / "h" / "report.json").read_text())
    pairs = data["hidden_state"]
    assert pairs, capsys.readouterr().out
    assert all(
        p["similarity"] >= 0.97 and p["a"]["action"].split()[0] != p["b"]["action"].split()[0]
        for p in pairs
    )
    assert [p["similarity"] for p in pairs] == sorted(
        (p["similarity"] for p in pairs), reverse=True
    )
    assert "Hidden state" in (tmp_path / "h" / "report.md").read_text()


def test_the_kubernetes_job_gives_each_pod_its_shard(tmp_path):
    """docker/experiment-job.yaml: the pod with completion index K runs shard K+1 of the
    completions, resuming into its own folder (the script run by sh, fakeserver stood in for)."""
    import re
    import subprocess
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docker" / "experiment-job.yaml").read_text()
    assert re.search(r"completionMode: Indexed", text)
    completions = int(re.search(r"completions: (\d+)", text).group(1))
    shards = re.search(r'name: SHARDS\s+value: "(\d+)"', text).group(1)
    assert int(shards) == completions
    script = re.search(r"args:\n\s+- >-\n((?:\s{14}.*\n)+)", text).group(1)
    script = " ".join(line.strip() for line in script.splitlines())
    seen = set()
    for index in range(completions):
        out = subprocess.run(
            [
                "sh",
                "-c",
                'fakeserver() { printf "%s\\n" "$@"; }; ' + script.replace("exec ", "", 1),
            ],
            env={
                "JOB_COMPLETION_INDEX": str(index),
                "SHARDS": shards,
                "EXPERT": "x {host}",
                "PATH": "/usr/bin:/bin",
            },
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.splitlines()
        shard = out[out.index("--shard") + 1]
        assert shard == f"{index + 1}/{completions}" and "--resume" in out
        seen.add(out[out.index("-o") + 1])
        assert out[out.index("--expert") + 1] == "x {host}"
    assert len(seen) == completions  # each pod its own folder


def test_a_campaign_file_is_fed_in_chunks_cut_at_sequence_headers(tmp_path):
    from fakeserver.commands.engine import _chunks
    from sequences.cases.seqfile import read_sequences, write_sequences

    cb = observed_case_base("memory", episodes=1, cycles=200, seed=0)
    seqs = [t.sequence for t in X.depth_trials(cb, targets=9, depths=(0, 3, 7), seed=1)]
    path = tmp_path / "all.jsonl"
    write_sequences(path, seqs)
    parts, total = _chunks([path], tmp_path / "parts", 20)
    assert total == sum(len(s) for s in seqs) and len(parts) > 2
    back = [s for p in parts for s in read_sequences(p)]
    assert back == read_sequences(path)  # every sequence once, whole, in order
    sizes = [sum(len(s) for s in read_sequences(p)) for p in parts]
    assert all(n < 20 + 9 for n in sizes[:-1]) and all(n >= 20 for n in sizes[:-1])
    assert _chunks([path], tmp_path / "one", 10**6) == ([path], total)


@pytest.mark.slow
def test_restart_between_gives_fresh_experts_before_every_sequence(tmp_path):
    cb = observed_case_base("reactive", episodes=1, cycles=120, seed=5)
    write_casebase(tmp_path / "cb.jsonl", cb)
    design = _design("depth", tmp_path / "cb.jsonl", runs=1, targets=3, depths=[0, 2])
    data = run_campaign(design, cb, tmp_path / "d", _expert("reactive", restart_between=True),
                        progress=False, out=io.StringIO())
    assert data["scores"]["depth/d0"]["scored"] == data["scores"]["depth/d2"]["scored"] == 3
    assert {v["paper_f"]["mean"] for v in data["scores"].values()} == {1.0}
    events = [json.loads(line) for line in (tmp_path / "d" / "logs" / "attempt-1" / "server.log").open()]
    starts = [e["client"] for e in events if e.get("event") == "sequence start"]
    assert len(starts) == len(set(starts)) == 6  # six sequences, each to a fresh expert
    assert data["meta"]["restart_between"] is True


def test_one_rule_names_the_experts_team_in_every_command(tmp_path):
    """--team given (even Expert) wins; else, as observed, the observed team, from a case
    base (experiment) or from the sequences' headers (run, acquire); else Expert."""
    from fakeserver.commands.expert_settings import case_base_teams, expert_team, sequence_teams
    from sequences.cases.problem import Sequence, SequenceHeader
    from sequences.cases.seqfile import write_sequences

    cb = observed_case_base("memory", episodes=1, cycles=30, seed=0)
    assert expert_team(None, True, case_base_teams(cb)) == "Stub" == cb.episodes[0].team
    assert expert_team(None, False, case_base_teams(cb)) == "Expert"
    assert expert_team("Expert", True, case_base_teams(cb)) == "Expert"
    path = tmp_path / "s.jsonl"
    write_sequences(path, [Sequence(SequenceHeader("a"), ()), Sequence(SequenceHeader("b", team="HELIOS_base"), ())])
    assert expert_team(None, True, sequence_teams([str(path)])) == "HELIOS_base"
    assert expert_team(None, False, sequence_teams([str(path)])) == "Expert"
    assert expert_team("Mine", True, sequence_teams([str(path)])) == "Mine"


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--expert", "stub-memory", "--sequences", "s.jsonl", "-o", "c.jsonl"],
        ["acquire", "--case-base", "cb.jsonl", "--expert", "stub-memory", "--split", "0.5", "--secondary", "s.jsonl",
         "-o", "camp"],
        ["experiment", "connecting", "--case-base", "cb.jsonl", "--expert", "stub-memory", "-o", "camp"],
    ],
)
def test_a_malformed_env_is_one_clear_error(argv, tmp_path, capsys, monkeypatch):
    from fakeserver.commands.cli import main

    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--env", "NOEQUALS"]) == 2
    assert "--env wants NAME=VALUE, got 'NOEQUALS'" in capsys.readouterr().err
    assert not (tmp_path / "camp").exists() and not (tmp_path / "c.jsonl").exists()


@pytest.mark.slow
def test_a_campaign_presents_each_run_as_it_is_designed_and_the_design_is_the_whole_one(tmp_path):
    """The trials are compiled a run at a time and each run presented while the next is
    designed: sequences.jsonl holds the very trials make_trials gives, in its order, every
    trial is answered, and a design that did not finish is made again on --resume."""
    from fakeserver.commands.campaign import make_trials, trial_units
    from sequences.cases.seqfile import read_sequences, sequence_to_lines

    cb = observed_case_base("memory", episodes=1, cycles=300, seed=5)
    write_casebase(tmp_path / "cb.jsonl", cb)
    design = {**_paper_connecting(tmp_path / "cb.jsonl", per_run=8), "runs": 3}
    whole = make_trials(design, cb)
    assert [t.id for unit in trial_units(design, cb) for t in unit] == [t.id for t in whole]
    camp = tmp_path / "c"
    data = run_campaign(design, cb, camp, _expert("memory", players=2), progress=False, out=io.StringIO())
    assert sorted(p.name for p in (camp / "compiled").iterdir()) == [f"part-000{k}.compiled" for k in (1, 2, 3)]
    written = read_sequences(camp / "sequences.jsonl")
    assert [s.id for s in written] == [t.sequence.id for t in whole]
    lines = (camp / "sequences.jsonl").read_text().splitlines()
    assert lines == [line for t in whole for line in sequence_to_lines(t.sequence)]
    state = json.loads((camp / "campaign.json").read_text())
    assert state["designed"] is True and state["trials"] == len(whole) == 48
    assert data["presentation"]["unanswered"] == [] and data["presentation"]["problems"] == sum(
        len(t.sequence.problems) for t in whole
    )
    assert {k: v["scored"] for k, v in data["scores"].items()} == {"connecting/with": 24, "connecting/without": 24}
    # a design cut short (the state says so): --resume designs it again and presents only
    # the trials no case log holds whole
    state["designed"], state["trials"] = False, None
    (camp / "campaign.json").write_text(json.dumps(state))
    (camp / "sequences.jsonl").write_text((camp / "sequences.jsonl").read_text()[:1000])
    out = io.StringIO()
    again = run_campaign(design, cb, camp, _expert("memory"), resume=True, progress=False, out=out)
    assert "resuming: 48 trials answered, 0 to present" in out.getvalue()
    assert json.loads((camp / "campaign.json").read_text())["designed"] is True
    assert [s.id for s in read_sequences(camp / "sequences.jsonl")] == [t.sequence.id for t in whole]
    assert again["scores"]["connecting/with"]["scored"] == 24
