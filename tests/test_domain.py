"""The domain core: trace import, case bases, similarity, search, mining, evaluation."""

from __future__ import annotations

import json

import attrs
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fakeserver.bridge.importer import import_caselog, import_trace
from sequences.active.mining import mine
from sequences.cases.case import CaseBase, read_casebase, write_casebase
from sequences.cases.caselog import CaseRecord, ClientRef, LoggedDatagram, case_record_line
from sequences.cases.problem import ACTION_ARITY, Action, Problem
from sequences.cases.scene import BodySense, Scene, SeenObject
from sequences.cases.seqfile import SequenceFileError, action_to_json
from sequences.experiments.evaluation import evaluate, format_table
from sequences.store.search import CaseIndex
from sequences.store.similarity import similarity

from paths import DATA


@pytest.fixture(scope="module")
def carleton():
    return import_trace(DATA / "turn_last_seen_ball_carleton_1.lsf.gz")


@pytest.fixture(scope="module")
def helios():
    return import_trace(DATA / "helios_base_l_7.lsf.gz")


# ------------------------------------------------------------------------------ import


def test_carleton_import_counts(carleton):
    episode, report = carleton
    # every dash, turn and kick of the trace is its cycle's first body command, so each is
    # a case's action; the one move comes before the first sense_body (no cycle yet), and
    # 3,209 cycles had no body command (no see in them, mostly: Krislet acts on sees)
    assert report.commands == {"dash": 2515, "turn": 1061, "kick": 46, "move": 1}
    assert report.cases == 6831 == len(episode.cases)
    assert report.actions == {"dash": 2515, "turn": 1061, "kick": 46, "none": 3209}
    assert report.errors == ()
    assert (episode.team, episode.side, episode.unum, episode.version) == ("Carleton", "l", 1, 9)
    assert sum(c.scene.objects is not None for c in episode.cases) == 4554  # every see in a cycle
    kick = next(c for c in episode.cases if c.action.name == "kick")
    assert any(o.kind == "ball" for o in kick.scene.objects)
    assert [c.index for c in episode.cases[:5]] == [0, 1, 2, 3, 4]
    assert episode.predecessors(3, 2) == episode.cases[1:3]


def test_helios_and_small_krislet(helios):
    episode, report = helios
    assert report.commands == {"dash": 2245, "turn": 1573, "kick": 16, "tackle": 1, "move": 13}
    assert report.actions["dash"] == 2245 and report.actions["tackle"] == 1
    small_ep, small = import_trace(DATA / "krislet_small_1.lsf")
    assert small.dropped_second_commands == 1  # two turns in one cycle: the second did not count
    assert small.actions["turn"] == 37 and small.commands["turn"] == 38
    plays = {c.play_mode for c in episode.cases}
    assert "play_on" in plays and "before_kick_off" in plays


def test_bad_trace_lines_are_reported_not_dropped(tmp_path):
    path = tmp_path / "t.lsf"
    path.write_text(
        "(init T (version 9))\n(sense_body 0 (view_mode high normal) (stamina 8000 1) "
        "(speed 0 0) (head_angle 0) (kick 0) (dash 0) (turn 0) (say 0) (turn_neck 0) (catch 0) "
        "(move 0) (change_view 0) (arm (movable 0) (expires 0) (target 0 0) (count 0)) "
        "(focus (target none) (count 0)) (tackle (expires 0) (count 0)))\n(see 0 ((b) 3\n(dash 40)\n"
    )
    episode, report = import_trace(path)
    assert [ln for ln, _ in report.errors] == [3]
    assert episode.cases[0].action == Action("dash", (40.0,))


def test_caselog_import(tmp_path):
    rec = {
        "kind": "case",
        "sequence": "s",
        "feed": 1,
        "step": 0,
        "role": "target",
        "cycle": 5,
        "time": 77,
        "client": {"team": "A", "side": "l", "unum": 3, "version": 19},
        "problem": {
            "kind": "problem",
            "step": 0,
            "time": 77,
            "play_mode": "play_on",
            "see": [{"id": "ball", "dist": 2.0, "dir": 10}],
            "body": {},
        },
        "commands": [],
        "action": {"name": "kick", "args": [50, 0]},
    }
    log = tmp_path / "cases.jsonl"
    log.write_text(
        json.dumps(rec)
        + "\n"
        + json.dumps({**rec, "step": 1, "problem": {**rec["problem"], "step": 1}})
        + "\nnot json\n"
    )
    episodes, report = import_caselog(log)
    assert report.cases == 2 and len(report.errors) == 1 and report.errors[0][0] == 3
    assert episodes[0].cases[0].action.name == "kick" and episodes[0].cases[0].time == 77


def test_casebase_round_trip_and_errors(tmp_path, carleton):
    episode, _ = carleton
    cb = CaseBase((attrs.evolve(episode, cases=episode.cases[:300]),))
    path = tmp_path / "cb.jsonl"
    write_casebase(path, cb)
    again = read_casebase(path)
    assert again == cb
    lines = path.read_text().splitlines()
    lines[5] = lines[5].replace('"dir":', '"dir":"left","x":', 1)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        SequenceFileError, match=r"cb.jsonl:6: cases\[3\]\.see\[0\]\.dir: expected a number"
    ):
        read_casebase(path)


# ------------------------------------------------------------------------------ similarity

kinds = st.sampled_from(["ball", "flag", "goal", "player", "line"])


@st.composite
def objects(draw):
    kind = draw(kinds)
    marker = ()
    team = unum = None
    close = False
    if kind == "flag":
        marker = draw(st.sampled_from([("c",), ("r", "t"), ("p", "l", "c"), ("t", "r", "10")]))
        close = draw(st.booleans()) and draw(st.booleans())
        marker = () if close else marker
    elif kind in ("goal", "line"):
        marker = (draw(st.sampled_from("lr")),)
    elif kind == "player":
        team = draw(st.sampled_from([None, "A", "B"]))
        unum = draw(st.none() | st.integers(1, 11)) if team else None
    dist = draw(st.none() | st.floats(0, 80))
    return SeenObject(kind, marker, team, unum, False, close, dist, draw(st.floats(-180, 180)))


scenes = st.builds(lambda objs: Scene(tuple(objs), BodySense()), st.lists(objects(), max_size=12))


@given(scenes, scenes)
@settings(max_examples=300, deadline=None)
def test_similarity_is_symmetric_bounded_and_one_for_identical(a, b):
    s_ab = similarity(a, b, "A", "A")
    s_ba = similarity(b, a, "A", "A")
    assert 0.0 <= s_ab <= 1.0
    assert s_ab == pytest.approx(s_ba, abs=1e-12)
    assert similarity(a, a, "A", "A") == pytest.approx(1.0)


def test_similarity_by_hand():
    ball = lambda d: SeenObject("ball", dist=d, dir=0.0)  # noqa: E731
    flag = SeenObject("flag", ("r", "t"), dist=30.0, dir=0.0)
    a = Scene((ball(5.0), flag), BodySense())
    b = Scene((ball(15.0), flag), BodySense())
    # ball: one pair 10 m apart -> 10/20 = 0.5; flag: identical -> 0; weights 1.0 and 0.3
    assert similarity(a, b) == pytest.approx(1 - (1.0 * 0.5 + 0.3 * 0.0) / 1.3)
    c = Scene((flag,), BodySense())  # no ball: the ball type is one object alone -> 1
    assert similarity(a, c) == pytest.approx(1 - 1.0 / 1.3)
    other_flag = SeenObject("flag", ("l", "t"), dist=30.0, dir=0.0)
    d = Scene((ball(5.0), other_flag), BodySense())  # two different flags never pair
    assert similarity(a, d) == pytest.approx(1 - 0.3 * 1.0 / 1.3)
    assert similarity(Scene(None), Scene(None)) == 1.0 and similarity(a, Scene(None)) == 0.0


# ------------------------------------------------------------------------------ search


@pytest.fixture(scope="module")
def index(carleton, helios):
    return CaseIndex(CaseBase((carleton[0], helios[0])))


def test_vectorised_scoring_equals_the_plain_similarity(index):
    rng = np.random.default_rng(3)
    for _ in range(300):
        i, j = (int(x) for x in rng.integers(len(index), size=2))
        ref = similarity(index.cases[i].scene, index.cases[j].scene, index.teams[i], index.teams[j])
        q = index.query_arrays(index.cases[i].scene, index.teams[i])
        assert index._exact(q, np.array([j]))[0] == pytest.approx(ref, abs=1e-12)


def test_nearest_equals_brute_force_on_random_queries(index):
    rng = np.random.default_rng(4)
    for _ in range(40):
        i = int(rng.integers(len(index)))
        scene = index.cases[i].scene
        if scene.objects is not None:  # perturb it: a query that is not in the base
            scene = attrs.evolve(
                scene,
                objects=tuple(
                    attrs.evolve(o, dir=o.dir + float(rng.normal(0, 3))) for o in scene.objects
                ),
            )
        got = index.nearest(scene, index.teams[i], k=1, exclude={i})
        ref = index.brute_force(scene, index.teams[i], k=1, exclude={i})
        assert got[0].similarity == pytest.approx(ref[0].similarity, abs=1e-12)


# ------------------------------------------------------------------------------ mining


def test_mining_finds_planted_problems(helios):
    episode = helios[0]
    primary = CaseBase((attrs.evolve(episode, cases=episode.cases[:1500]),))
    # the secondary: known-looking cases, one scene seen nowhere in the primary, and a kick
    known = list(episode.cases[100:140])
    weird = attrs.evolve(
        known[0], scene=Scene((SeenObject("ball", dist=0.4, dir=170.0),), BodySense()), index=40
    )
    kick = next(c for c in episode.cases[1500:] if c.action.name == "kick")
    secondary = CaseBase(
        (
            attrs.evolve(
                episode,
                id="sec",
                cases=tuple(
                    attrs.evolve(c, episode="sec", index=i)
                    for i, c in enumerate([*known, weird, kick])
                ),
            ),
        )
    )
    found = mine(primary, secondary, threshold=0.5, rare_below=0.01)
    by_index = {p.index: p for p in found}
    assert 40 in by_index and "uncovered" in by_index[40].reasons
    assert 41 in by_index and "rare" in by_index[41].reasons and by_index[41].action == "kick"
    assert all(i not in by_index for i in range(40))  # the primary's own cases are covered


# ------------------------------------------------------------------------------ evaluation


def test_evaluation_by_hand():
    # known:    dash dash dash turn turn kick
    # answered: dash dash turn turn dash dash
    pairs = [
        ("dash", "dash"),
        ("dash", "dash"),
        ("dash", "turn"),
        ("turn", "turn"),
        ("turn", "dash"),
        ("kick", "dash"),
    ]
    ev = evaluate(pairs)
    s = {x.action: x for x in ev.scores}
    assert (s["dash"].precision, s["dash"].recall) == (pytest.approx(2 / 4), pytest.approx(2 / 3))
    assert s["dash"].f == pytest.approx(2 * 0.5 * (2 / 3) / (0.5 + 2 / 3))
    assert (s["turn"].precision, s["turn"].recall, s["turn"].f) == (0.5, 0.5, 0.5)
    # kick was never answered: P = 0, F = 0, and it counts in the mean
    assert (s["kick"].precision, s["kick"].recall, s["kick"].f) == (0.0, 0.0, 0.0)
    assert ev.global_f == pytest.approx((s["dash"].f + 0.5 + 0.0) / 3)
    assert ev.confusion == {
        "dash": {"dash": 2, "turn": 1},
        "kick": {"dash": 1},
        "turn": {"dash": 1, "turn": 1},
    }
    assert "global F = 0.357 over 3 actions, 6 cases" in format_table(ev)  # (4/7 + 1/2 + 0) / 3
    perfect = evaluate([("dash", "dash"), ("turn", "turn")])
    assert perfect.global_f == 1.0


def test_the_store_cache_of_a_json_case_base_round_trip_and_staleness(tmp_path, carleton):
    import os
    import time

    from sequences.store.arrow import StoredCases, open_store
    from sequences.store.opening import cache_path, load_casebase

    episode, _ = carleton
    cb = CaseBase((attrs.evolve(episode, cases=episode.cases[:400]),))
    path = tmp_path / "cb.jsonl"
    write_casebase(path, cb)
    assert not cache_path(path).exists()  # no cache yet
    assert load_casebase(path) == cb  # reads the JSON, writes the store beside it
    assert cache_path(path).exists()
    again = load_casebase(path)
    assert isinstance(again.episodes[0].cases, StoredCases)  # mapped from the cache
    assert again == cb
    # the JSON changes: the cache is stale and not used, and is written again
    write_casebase(path, CaseBase((attrs.evolve(episode, cases=episode.cases[:10]),)))
    os.utime(path, ns=(time.time_ns(), time.time_ns() + 10**9))
    assert len(load_casebase(path)) == 10
    assert len(open_store(cache_path(path))) == 10
    # a damaged cache is passed over and written again
    cache_path(path).write_bytes(b"ARROW1 and then nothing")
    assert len(load_casebase(path)) == 10
    assert len(open_store(cache_path(path))) == 10


def test_episode_stretch_orders_cuts_connects_and_warms_up(helios):
    from sequences.connecting.build import episode_stretch

    cb = CaseBase((helios[0],))
    orig = episode_stretch(cb, "helios_base_l_7", 250, 300, context=5)
    roles = [p.role for p in orig.problems]
    assert roles[:5] == ["context"] * 5 and set(roles[5:]) == {"target"}
    assert [p.time for p in orig.problems[5:]] == sorted(p.time for p in orig.problems[5:])
    rnd = episode_stretch(cb, "helios_base_l_7", 250, 300, order="random", seed=3)
    assert sorted(p.time for p in rnd.problems) == [p.time for p in orig.problems[5:]]
    assert [p.time for p in rnd.problems] != [p.time for p in orig.problems[5:]]
    cut = episode_stretch(cb, "helios_base_l_7", 250, 300, cut=5)
    conn = episode_stretch(cb, "helios_base_l_7", 250, 300, cut=5, connect=True)
    assert len([p for p in cut.problems if p.role == "target"]) == len(
        [p for p in conn.problems if p.role == "target"]
    )
    assert any(p.role == "connecting" for p in conn.problems) and all(
        p.role == "target" for p in cut.problems
    )
    assert all(p.answer is not None for p in orig.problems)


def test_connecting_many_problems_equals_connecting_each(index, helios):
    """connect_problems makes all connections in one batch; each sequence is what
    connect_problem makes of its target alone, and walks from the nearest case to it."""
    from sequences.cases.problem import Problem
    from sequences.cases.scene import Scene
    from sequences.connecting.build import connect_problem, connect_problems

    cases = [c for c in helios[0].cases if c.scene.objects][100:400:60]
    # every other object of a known scene: a problem no case equals
    targets = [
        (f"t{k}", Problem(Scene(c.scene.objects[::2], c.scene.body), c.time))
        for k, c in enumerate(cases)
    ]
    batch = connect_problems(index, targets, 0.05, context=2)
    assert len(batch) == len(targets)
    for seq, (tid, target) in zip(batch, targets, strict=True):
        alone = connect_problem(index, target, tid, 0.05, context=2)
        assert seq == alone
        assert seq.problems[-1].role == "target" and seq.problems[-1].scene == target.scene
        assert [p.role for p in seq.problems[:3]] == ["context"] * 3
        found = index.nearest(target.scene, None, k=1)[0]
        assert seq.header.source_case == found.case.key
    assert all(any(p.role == "connecting" for p in s.problems) for s in batch)


def test_a_connection_announces_the_targets_play_mode_as_long_before_it_as_the_game_did(helios):
    """helios-base turns two cycles after a goal is announced, then moves. A connection from
    a case in play_on to that move keeps play_on until the two cycles before the target (so
    the daemon's referee hear comes there); without the mode's age every step has goal_l."""
    import attrs as _attrs

    from sequences.cases.problem import Problem
    from sequences.connecting.build import case_problem, connect_problems, mode_age

    episode = helios[0]
    cases = list(episode.cases)
    i = next(k for k, c in enumerate(cases) if c.action.name == "move" and c.play_mode == "goal_l")
    assert mode_age(cases, i) == 2 and [c.play_mode for c in cases[i - 3 : i + 1]] == ["play_on", *["goal_l"] * 3]
    assert mode_age(cases, 0) == 0
    played = _attrs.evolve(episode, cases=tuple(c for c in cases[: i - 20] if c.play_mode == "play_on" and c.scene.objects))
    index = CaseIndex(CaseBase((played,)))
    target = _attrs.evolve(case_problem(cases[i], "target"), answer=None)
    assert isinstance(target, Problem) and target.play_mode == "goal_l"
    aged, plain = (connect_problems(index, [("m", target)], 0.05, mode_ages=ages)[0] for ages in ([2], None))
    for seq in (aged, plain):
        assert seq.problems[0].role == "context" and seq.problems[-1].role == "target"
        assert all(p.play_mode == "play_on" for p in seq.problems if p.role == "context")  # the nearest case's own
    steps = [p for p in aged.problems if p.role == "connecting"]
    assert len(steps) > 3
    assert [p.play_mode for p in steps] == ["play_on"] * (len(steps) - 2) + ["goal_l"] * 2
    assert all(p.play_mode == "goal_l" for p in plain.problems if p.role == "connecting")
    # the stimuli are the same either way: only the mode moves
    assert [p.scene for p in aged.problems] == [p.scene for p in plain.problems]
    with pytest.raises(ValueError, match="mode ages"):
        connect_problems(index, [("m", target)], 0.05, mode_ages=[1, 2])


def test_a_half_time_kick_off_is_connected_to_from_play_as_the_game_came_to_it(helios):
    """The second half's first cycle (before_kick_off at 1500, where helios-base moves at
    once) follows play_on in the game. From a nearest case that is itself in before_kick_off
    (the first half's), the connecting steps carry play_on, so that the referee announces
    before_kick_off at the target; without the mode before, they stay in before_kick_off
    (the expert had moved, and turned at the target)."""
    import attrs as _attrs

    from sequences.connecting.build import case_problem, connect_problems, mode_age, mode_before

    episode = helios[0]
    cases = list(episode.cases)
    i = next(k for k, c in enumerate(cases) if c.time == 1500 and c.action.name == "move")
    assert (mode_age(cases, i), mode_before(cases, i)) == (0, "play_on")
    assert mode_before(cases, 0) is None  # the game starts in before_kick_off
    g = next(k for k, c in enumerate(cases) if c.action.name == "move" and c.play_mode == "goal_l")
    assert mode_before(cases, g) == "play_on"
    kick_off = _attrs.evolve(episode, cases=tuple(c for c in cases[:300] if c.play_mode == "before_kick_off" and c.scene.objects))
    assert kick_off.cases
    index = CaseIndex(CaseBase((kick_off,)))
    target = _attrs.evolve(case_problem(cases[i], "target"), answer=None)
    came, stayed = (
        connect_problems(index, [("k", target)], 0.05, mode_ages=[0], modes_before=before)[0]
        for before in (["play_on"], None)
    )
    assert came.problems[0].play_mode == "before_kick_off"  # the nearest case's own
    assert [p.play_mode for p in came.problems if p.role == "connecting"] == ["play_on"] * sum(
        p.role == "connecting" for p in came.problems
    )
    assert came.problems[-1].play_mode == "before_kick_off"
    assert {p.play_mode for p in stayed.problems} == {"before_kick_off"}
    with pytest.raises(ValueError, match="modes before"):
        connect_problems(index, [("k", target)], 0.05, mode_ages=[0], modes_before=[None, None])


def test_play_modes_of_referee_messages(helios):
    from fakeserver.protocol import play_mode_of

    assert play_mode_of("goal_l_2") == "goal_l" and play_mode_of("kick_in_r") == "kick_in_r"
    assert (
        play_mode_of("foul_charge_l") == "foul_charge_l" and play_mode_of("yellow_card_l_5") is None
    )
    episode = helios[0]
    # after the left team's goal at cycle 267 the clock stands at 268 in goal_l; the
    # referee's kick_off_r comes in the step that opens cycle 269 (just before its
    # sense_body), and the kick-off is taken inside it (play_on)
    at_268 = [c for c in episode.cases if c.time == 268]
    assert {c.play_mode for c in at_268} == {"goal_l"} and len(at_268) == 51
    assert all(c.clock_stopped for c in at_268[1:]) and not at_268[0].clock_stopped
    (kick_off,) = [c for c in episode.cases if c.time == 269]
    referee = [(h.message, h.offset_ms) for h in kick_off.scene.heard if h.sender == "referee"]
    assert kick_off.play_mode == "kick_off_r" and referee == [("kick_off_r", -0.1), ("play_on", None)]
    game = json.loads(episode.game)
    assert len(game["player_types"]) == 18 and [7, 6] in game["change_player_types"]
    assert game["server_params"]["auto_mode"] is True


def test_a_tired_player_stays_tired_in_a_sequence_file():
    from sequences.cases.seqfile import read_sequence_text, sequence_to_lines

    from helpers import numbered_sequence

    seq = numbered_sequence(1)
    lines = list(sequence_to_lines(seq))
    lines[1] = lines[1].replace('"stamina":8000', '"stamina":0')
    assert '"stamina":0' in lines[1]
    (back,) = read_sequence_text("\n".join(lines))
    assert back.problems[0].scene.body.stamina == 0.0


def test_read_headers_reads_the_headers_alone(tmp_path):
    from sequences.cases.seqfile import read_headers, read_sequences, write_sequences

    from helpers import numbered_sequence

    path = tmp_path / "s.jsonl"
    write_sequences(path, [numbered_sequence(5, "a", team="T", unum=7), numbered_sequence(3, "b")])
    assert read_headers(path) == [s.header for s in read_sequences(path)]
    assert [h.id for h in read_headers(path)] == ["a", "b"]


def test_the_store_cache_keeps_every_timing_field_and_a_cases_source(tmp_path, carleton):
    """The phase lock needs answer_offset_ms: a case base read the second time (from its
    cache) lost it, and a sequence made from it left the lock nothing to lock to."""
    from sequences.store.opening import load_casebase

    episode, _ = carleton
    cases = tuple(
        attrs.evolve(c, answer_offset_ms=9.5 + i, see_offset_ms=40.0, cycle_ms=100.9, since_init_ms=70.0 + 100 * i,
                     clock_stopped=i % 7 == 0, source=f"active: round 1, s{i}" if i % 2 else None)
        for i, c in enumerate(episode.cases[:50])
    )  # fmt: skip
    cb = CaseBase((attrs.evolve(episode, cases=cases),))
    path = tmp_path / "cb.jsonl"
    write_casebase(path, cb)
    assert load_casebase(path) == cb
    assert load_casebase(path) == cb  # the second time, from the store beside it


# ------------------------------------------------------------------------------ case log lines


def _reference_case_line(r: CaseRecord, problem_json: str) -> str:
    """The record line as json.dumps of its dict (how the log was written before the line
    was spelt out field by field): the fast writer must give this text exactly."""
    head = {
        "kind": "case",
        "sequence": r.sequence,
        "feed": r.feed,
        "step": r.step,
        "role": r.role,
        "cycle": r.cycle,
        "time": r.time,
        "client": {"team": r.client.team, "side": r.client.side, "unum": r.client.unum, "version": r.client.version,
                   "id": r.client.id, "seat": r.client.seat},
        "commands": [{"raw": d.raw, "parsed": list(d.parsed), "error": d.error} for d in r.commands],
        "action": action_to_json(r.action),
        "executed": r.executed,
        "answer": None if r.answer is None else action_to_json(r.answer),
        "wall": round(r.wall, 6),
    }
    if r.held != 1:
        head["held"] = r.held
    if r.observer is not None:
        head["observer"] = round(r.observer, 4)
    text = json.dumps(head, separators=(",", ":"))
    return f'{text[:-1]},"problem":{problem_json}}}'


texts = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12)
finite_or_not = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-1000, 1000).map(float)
@st.composite
def actions(draw):
    name = draw(st.sampled_from(sorted(ACTION_ARITY)))
    n = draw(st.sampled_from(sorted(ACTION_ARITY[name])))
    args = tuple(draw(finite_or_not) for _ in range(n))
    others = draw(st.lists(st.tuples(texts, st.lists(texts, max_size=2).map(tuple)), max_size=2))
    return Action(name, args, tuple(others))


@given(
    st.builds(
        CaseRecord,
        sequence=texts,
        feed=st.integers(0, 10**6),
        step=st.integers(0, 10**6),
        role=texts,
        cycle=st.integers(0, 10**7),
        time=st.integers(-1, 10**5),
        client=st.builds(ClientRef, team=texts, unum=st.integers(1, 11), side=st.none() | st.sampled_from("lr"), version=st.none() | st.integers(1, 19),
                         id=st.none() | st.integers(1, 10**6), seat=st.integers(1, 22)),
        problem=st.just(Problem(Scene(None), 0)),
        action=actions(),
        executed=st.booleans(),
        commands=st.lists(st.builds(LoggedDatagram, texts, st.lists(texts, max_size=3).map(tuple), st.booleans()), max_size=3).map(tuple),
        answer=st.none() | actions(),
        wall=st.floats(0, 2e9),
        held=st.integers(1, 5),
        observer=st.none() | st.floats(0, 200),
    )
)
@settings(max_examples=300, deadline=None)
def test_a_case_line_is_the_json_of_its_fields(record):
    line = case_record_line(record, '{"kind":"problem"}')
    assert line == _reference_case_line(record, '{"kind":"problem"}')
    assert json.loads(line)["problem"] == {"kind": "problem"}


opt_num = st.none() | st.floats(-1e6, 1e6) | st.integers(-1000, 1000).map(float)


@st.composite
def full_objects(draw):
    o = draw(objects())
    chg = draw(st.booleans())
    return attrs.evolve(
        o,
        goalie=o.kind == "player" and o.unum is not None and draw(st.booleans()),
        dist_chg=draw(st.floats(-50, 50)) if chg else None,
        dir_chg=draw(st.floats(-180, 180)) if chg else None,
        body=draw(opt_num),
        head=draw(opt_num),
        point_dir=draw(opt_num),
        action=draw(st.sampled_from([None, "t", "k"])),
    )


@given(full_objects())
@settings(max_examples=300, deadline=None)
def test_a_seen_object_reads_back_as_written(o):
    """The reader builds objects positionally from a remembered id: every field lands where
    it belongs."""
    from sequences.cases.seqfile import Where, object_from_json, object_to_json

    assert object_from_json(json.loads(json.dumps(object_to_json(o))), Where("x", 1), "o") == o


def test_a_gap_inside_a_stoppage_keeps_the_clock_standing(helios):
    """Two cases of one episode and one time: the recorded clock stood still from one to
    the other (it never goes back), so the jump and the steps that stand for the cases
    between keep the wire time standing too; across a change of time they do not."""
    from sequences.connecting.build import bridge_pairs, case_problem

    cases = helios[0].cases
    at_268 = [c for c in cases if c.time == 268]
    start, end = at_268[3], at_268[12]
    assert case_problem(end, after=start, cut=True).clock_stopped
    assert case_problem(end, after=at_268[0], cut=True).clock_stopped  # the stoppage's first
    assert not case_problem(end, after=start).clock_stopped  # not said to be a cut in order
    moved = next(c for c in cases if c.time == 267)
    assert not case_problem(end, after=moved, cut=True).clock_stopped  # it moved to 268
    later = next(c for c in cases if c.time == 290)
    assert not case_problem(later, after=start, cut=True).clock_stopped
    pairs = [(case_problem(start), case_problem(end)), (case_problem(moved), case_problem(end))]
    cycles = [end.index - start.index, end.index - moved.index]
    inside, across = bridge_pairs(pairs, 0.05, team=helios[0].team, cycles=cycles)
    assert inside and all(p.clock_stopped for p in inside)
    assert across and not any(p.clock_stopped for p in across)
    # not known to be of one episode (no cycles): the steps do not stop the clock
    (unknown,) = bridge_pairs(pairs[:1], 0.05, team=helios[0].team)
    assert not any(p.clock_stopped for p in unknown)
