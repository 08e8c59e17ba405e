"""Fidelity: a recorded stretch reaches the wire with the recording's timing. The sans-IO core
driven with plain calls (what each cycle sends, with which time), and trace import against
the recorded arrival times."""

from __future__ import annotations

import json

import attrs
import pytest

from fakeserver.bridge.importer import import_trace
from fakeserver.core.servercore import ServerCore
from fakeserver.protocol import (
    ClientConnection,
    Hear,
    Init,
    SenseBody,
    parse_server_message,
)
from fakeserver.protocol.timing import classic_see_offsets
from sequences.cases.case import CaseBase
from sequences.cases.problem import Action, Problem, Sequence, SequenceHeader
from sequences.cases.scene import BodySense, Heard, Scene, SeenObject
from sequences.connecting.build import episode_stretch

ADDR = ("127.0.0.1", 40001)


def _client(core: ServerCore, version: int = 19) -> int:
    got = core.receive_init_port(ADDR, ClientConnection(version).send(Init("T", float(version))))
    return next(o.client for o in got.outputs if type(o).__name__ == "Opened")


def _problem(t: int, stopped=False, mode="play_on", heard=(), see_offset=None) -> Problem:
    see = (SeenObject("ball", dist=5.0, dir=0.0),)
    scene = Scene(see, BodySense(capacity=130600.0), tuple(heard))
    return Problem(scene, t, mode, "target", see_offset, Action("dash", (1.0,)), stopped)


def _feed(core, problems, **header):
    feed = core.queue.new(Sequence(SequenceHeader("s", **header), tuple(problems)), "t", None)
    core.queue.enqueue(feed)
    return feed


def _events(core, cid, cycle, version=19):
    """Every datagram of the cycle to the client, parsed, in order (start, then later)."""
    out = []
    for s in cycle.sends:
        if s.client == cid:
            out.append(parse_server_message(s.data.rstrip(b"\0").decode("latin-1"), version))
    for offset, client, kind, index in cycle.later:
        if client == cid:
            msg = core.later_message(client, kind, index)
            out.append((offset, parse_server_message(msg.data.rstrip(b"\0").decode("latin-1"), version)))
    return out


def _times(events) -> list[int]:
    return [e.time for e in events if isinstance(e, SenseBody)]


def test_the_wire_time_stands_still_where_the_recorded_clock_did():
    core = ServerCore()
    cid = _client(core)
    stops = [False, False, True, True, False, True, False]
    _feed(core, [_problem(100 + i, s) for i, s in enumerate(stops)])
    times = []
    for k in range(len(stops) + 3):  # and idle after the sequence
        times += _times(_events(core, cid, core.begin_cycle(k)))
    assert times == [1, 2, 2, 2, 3, 3, 4, 4, 4, 4]


def test_before_kick_off_the_clock_stays_at_zero_and_idle_it_stands():
    core = ServerCore()
    cid = _client(core)
    times = [_times(_events(core, cid, core.begin_cycle(k))) for k in range(3)]
    assert times == [[0], [0], [0]]
    _feed(core, [_problem(0, mode="before_kick_off"), _problem(0, True, "before_kick_off"), _problem(1)])
    times = [_times(_events(core, cid, core.begin_cycle(k))) for k in range(3, 7)]
    assert times == [[0], [0], [1], [1]]


def _modes(events) -> list[str]:
    return [e.message for e in events if isinstance(e, Hear) and e.sender == "referee"]


def test_a_first_sequence_that_opens_mid_game_is_led_in_by_cycles_before_kick_off():
    """rcssserver sends a new player sense_body at time 0, before kick-off, before its clock
    runs; ORCA does not parse a hear before it has acted once in them."""
    core = ServerCore(lead_in_cycles=3)
    cid = _client(core)
    _feed(core, [_problem(500), _problem(501)])
    cycles = [_events(core, cid, core.begin_cycle(k)) for k in range(5)]
    assert [_times(c) for c in cycles] == [[0], [0], [0], [1], [2]]
    assert [_modes(c) for c in cycles] == [[], [], [], ["play_on"], []]
    assert core.clients[cid].presenting is not None and cycles[3].index(Hear(1, "referee", "play_on")) == 0
    _feed(core, [_problem(900)])  # its clock has left the kick-off: no lead-in again
    assert _times(_events(core, cid, core.begin_cycle(5))) == [3]


def test_a_lead_in_to_another_mode_than_play_on_ends_in_the_kick_off_taken():
    """rcssserver's game goes from before_kick_off through a kick-off into play: a first
    sequence opening in a free kick meets the agent in play (ORCA reads no free_kick_r, and
    straight out of before_kick_off would stay there with its clock stopped)."""
    core = ServerCore(lead_in_cycles=3)
    cid = _client(core)
    _feed(core, [_problem(270, mode="free_kick_r"), _problem(271, mode="free_kick_r")])
    cycles = [_events(core, cid, core.begin_cycle(k)) for k in range(5)]
    assert [_times(c) for c in cycles] == [[0], [0], [1], [2], [3]]
    assert [_modes(c) for c in cycles] == [[], [], ["play_on"], ["free_kick_r"], []]
    assert core.clients[cid].presenting[1] == 1 and not core.clients[cid].kick_off


@pytest.mark.parametrize(
    ("ended", "opens", "heard"),
    [
        ("before_kick_off", "free_kick_r", ["play_on", "free_kick_r"]),
        ("goal_l", "offside_l", ["play_on", "offside_l"]),
        ("goal_l", "kick_off_r", ["kick_off_r"]),  # rcssserver's own way on from a goal
        ("play_on", "free_kick_r", ["free_kick_r"]),
    ],
)
def test_a_sequence_opening_in_play_after_one_ended_before_a_kick_off_has_it_taken(ended, opens, heard):
    core = ServerCore()
    cid = _client(core)
    _feed(core, [_problem(10, mode=ended)])
    _feed(core, [_problem(500, mode=opens)])
    _events(core, cid, core.begin_cycle(0))
    assert _modes(_events(core, cid, core.begin_cycle(1))) == heard


@pytest.mark.parametrize("opening", ["before_kick_off", "start_play_mode"])
def test_a_sequence_that_opens_before_kick_off_is_its_own_lead_in(opening):
    core = ServerCore(lead_in_cycles=3)
    cid = _client(core)
    if opening == "before_kick_off":
        _feed(core, [_problem(0, mode="before_kick_off"), _problem(1)])
    else:  # the header says the first problem is shown in before_kick_off
        _feed(core, [_problem(700), _problem(701)], start_play_mode="before_kick_off")
    # at once: the first cycle shows its first problem, the next its second (the kick-off
    # taken), and it is over after them: no cycles of lead-in before it
    steps, modes = [], []
    for k in range(3):
        modes.append(_modes(_events(core, cid, core.begin_cycle(k))))
        presenting = core.clients[cid].presenting
        steps.append(None if presenting is None else presenting[1])
    assert steps == [0, 1, None]
    assert modes == [[], ["play_on"], []]
    assert core.feed_summaries("s")[0]["state"] == "done"


def test_connecting_steps_do_not_stop_the_clock():
    """Connecting problems all carry their end's time; only clock_stopped stops the clock."""
    core = ServerCore()
    cid = _client(core)
    _feed(core, [_problem(500), *[_problem(900) for _ in range(4)]])
    times = [_times(_events(core, cid, core.begin_cycle(k)))[0] for k in range(5)]
    assert times == [1, 2, 3, 4, 5]


def test_referee_hears_that_opened_the_cycle_come_before_its_sense_body():
    core = ServerCore()
    cid = _client(core)
    goal = Heard("referee", "goal_l_1", offset_ms=-0.1)
    mate = Heard("player", "hello", 30.0, "our", 3, offset_ms=0.1)
    own = Heard("self", "what the observed player said", offset_ms=0.1)
    _feed(core, [_problem(10), _problem(11, mode="goal_l", heard=(goal, mate, own))])
    core.begin_cycle(0)
    events = _events(core, cid, core.begin_cycle(1))
    kinds = [(type(e).__name__, getattr(e, "message", None)) for e in events]
    # the referee before the sense_body; no second play-mode hear; the recorded self echo
    # is not replayed; the teammate after the sense_body, before the see
    assert kinds == [
        ("Hear", "goal_l_1"),
        ("SenseBody", None),
        ("Hear", "hello"),
        ("See", None),
    ]


def test_a_mid_cycle_referee_call_does_not_repeat_in_the_next_cycle():
    core = ServerCore()
    cid = _client(core)
    play_on = Heard("referee", "play_on", offset_ms=9.0)
    _feed(core, [_problem(10, mode="kick_off_l", heard=(play_on,)), _problem(11)])
    first = _events(core, cid, core.begin_cycle(0))
    second = _events(core, cid, core.begin_cycle(1))
    assert [e.message for e in first if isinstance(e, Hear)] == ["kick_off_l", "play_on"]
    assert [e for e in second if isinstance(e, Hear)] == []


def test_with_recorded_timing_every_message_comes_at_its_offset():
    core = ServerCore()
    cid = _client(core, version=7)
    later_referee = Heard("referee", "play_on", offset_ms=9.0)
    _feed(
        core,
        [_problem(10, heard=(later_referee,), see_offset=40.0), _problem(11, see_offset=90.0)],
        timing="recorded",
    )
    first = _events(core, cid, core.begin_cycle(0), 7)
    second = _events(core, cid, core.begin_cycle(1), 7)
    timed = [(o, type(e).__name__) for o, e in (x for x in first if isinstance(x, tuple))]
    assert timed == [(9.0, "Hear"), (40.0, "See")]
    assert [(o, type(e).__name__) for o, e in (x for x in second if isinstance(x, tuple))] == [
        (90.0, "See")
    ]


def test_a_held_problem_is_answered_over_its_cycles(tmp_path):
    core = ServerCore()
    cid = _client(core)
    problems = [_problem(10), _problem(11)]
    feed = core.queue.new(Sequence(SequenceHeader("s"), tuple(problems)), "t", None, hold=3)
    core.queue.enqueue(feed)
    records = []
    answers = [None, b"(turn 5)\0", b"(dash 9)\0", None, None, b"(kick 1 2)\0"]
    for k, data in enumerate(answers):
        records += core.begin_cycle(k).records
        if data is not None:
            core.receive_dedicated(cid, ADDR, data)
    records += core.begin_cycle(len(answers)).records
    cases = [core.case_record(r) for r in records if hasattr(r, "step")]
    assert [(c.step, c.action, c.held) for c in cases] == [
        (0, Action("turn", (5.0,)), 3),
        (1, Action("kick", (1.0, 2.0)), 3),
    ]
    assert [len(c.commands) for c in cases] == [2, 1]


def test_a_held_problem_is_answered_after_its_see_reached_the_agent():
    """A timer agent's command that comes before a held problem's see answers what it was
    shown before (Krislet's 200 ms tick reads its last see): the answer is the first body
    command after the see; rcssserver still ran the first one of the cycle."""
    core = ServerCore()
    cid = _client(core, 7)
    problems = (_problem(10, see_offset=40.0), _problem(11, see_offset=40.0))
    feed = core.queue.new(Sequence(SequenceHeader("s", timing="recorded"), problems), "t", None, hold=2)
    core.queue.enqueue(feed)
    records = []

    def cycle(k, before=None, after=None):
        c = core.begin_cycle(k)
        records.extend(c.records)
        if before:
            assert not core.receive_dedicated(cid, ADDR, before).first_answer
        assert [kind for _o, client, kind, _i in c.later if client == cid] == ["see"]
        core.later_message(cid, "see", 0)
        if after:
            assert core.receive_dedicated(cid, ADDR, after).first_answer

    cycle(0, b"(turn 5)\0", b"(dash 9)\0")  # the turn before the see, the dash after it
    cycle(1, b"(dash 3)\0")
    cycle(2, b"(turn 7)\0")  # the second problem: the turn before its see ...
    cycle(3, None, b"(kick 1 2)\0")  # ... the kick in its next cycle, after it
    records += core.begin_cycle(4).records
    cases = [core.case_record(r) for r in records if hasattr(r, "step")]
    assert [(c.step, c.action, c.held) for c in cases] == [
        (0, Action("dash", (9.0,)), 2),
        (1, Action("kick", (1.0, 2.0)), 2),
    ]
    assert [len(c.commands) for c in cases] == [3, 2]
    assert cases[0].executed is False  # the server ran the turn, the cycle's first


def test_a_held_problems_answer_comes_not_at_once_after_its_see():
    """A command that comes within a few milliseconds of the see was made before the agent
    had read it (its timer fired while the see waited in its socket): not the answer."""
    from fakeserver.core.client import REACTION_S

    core = ServerCore()
    cid = _client(core, 7)
    feed = core.queue.new(
        Sequence(SequenceHeader("s", timing="recorded"), (_problem(10, see_offset=40.0),)), "t", None, hold=2
    )
    core.queue.enqueue(feed)
    records = list(core.begin_cycle(0).records)
    core.later_message(cid, "see", 0, now=100.0)
    assert not core.receive_dedicated(cid, ADDR, b"(turn 5)\0", now=100.0 + REACTION_S / 4).first_answer
    assert core.receive_dedicated(cid, ADDR, b"(dash 9)\0", now=100.0 + REACTION_S * 2).first_answer
    records += core.begin_cycle(1).records + core.begin_cycle(2).records
    (case,) = [core.case_record(r) for r in records if hasattr(r, "step")]
    assert case.action == Action("dash", (9.0,)) and len(case.commands) == 2


def test_a_synch_see_players_held_problem_is_answered_not_at_once_after_its_see():
    """The see of a synch-see player goes out with the cycle's rest: the shell says when."""
    from fakeserver.core.client import REACTION_S

    core = ServerCore()
    cid = _client(core, 19)
    core.receive_dedicated(cid, ADDR, b"(synch_see)\0")
    feed = core.queue.new(Sequence(SequenceHeader("s", timing="recorded"), (_problem(10), _problem(11))), "t", None, hold=2)
    core.queue.enqueue(feed)
    records = []
    for k, now in enumerate((100.0, 100.1, 100.2, 100.3)):
        records += core.begin_cycle_heads(k).records
        rest = core.cycle_rest(k, now)
        if k in (0, 2):
            assert any(s.client == cid and s.data.startswith(b"(see ") for s in rest.sends)
            assert not core.receive_dedicated(cid, ADDR, b"(turn 5)\0", now=now + REACTION_S / 4).first_answer
            assert core.receive_dedicated(cid, ADDR, b"(dash 9)\0", now=now + REACTION_S * 2).first_answer
    records += core.begin_cycle_heads(4).records
    cases = [core.case_record(r) for r in records if hasattr(r, "step")]
    assert [c.action for c in cases] == [Action("dash", (9.0,))] * 2


# -- import against the recorded arrival times ----------------------------------------------


@pytest.fixture(scope="module")
def orca(data_dir):
    timed, _ = import_trace(data_dir / "orca_l_7.jsonl.gz")
    untimed, _ = import_trace(data_dir / "orca_l_7.lsf.gz")
    return timed, untimed


def test_lsf_see_offsets_by_rcssserver_rule_match_the_arrival_times(orca):
    timed, untimed = orca
    assert len(timed.cases) == len(untimed.cases) == 3954
    pairs = [(a.see_offset_ms, b.see_offset_ms) for a, b in zip(timed.cases, untimed.cases, strict=True)]
    # a see in the same cycles, at the same visual check: within a tick (10 ms) of arrival
    assert all((a is None) == (b is None) for a, b in pairs)
    diffs = sorted(abs(a - b) for a, b in pairs if a is not None)
    assert len(diffs) == 2636 and diffs[len(diffs) // 2] < 1.0 and diffs[-1] < 11.0


def test_the_rule_alone_reproduces_the_recorded_see_pattern(orca):
    timed, _ = orca
    has = [c.see_offset_ms is not None for c in timed.cases]
    views = [(c.scene.body.view_width, c.scene.body.view_quality) for c in timed.cases]
    offsets = classic_see_offsets(has, views)
    assert [o is not None for o in offsets] == has
    assert set(offsets) - {None} <= {0.0, 20.0, 30.0, 40.0, 50.0, 70.0, 80.0, 90.0}


def test_import_keeps_the_stopped_clock_and_the_referee_in_the_cycle_it_opened(orca):
    timed, untimed = orca
    for episode in (timed, untimed):
        cases = episode.cases
        assert sum(c.clock_stopped for c in cases) == 953  # 3,954 sense_body, 3,000 cycles
        assert all(c.time == cases[c.index - 1].time for c in cases if c.clock_stopped)
    # the goal at 757: the referee's goal_l_1 opens the cycle whose time is 758
    (goal,) = [c for c in timed.cases if any(h.message == "goal_l_1" for h in c.scene.heard)]
    assert goal.time == 758 and goal.play_mode == "goal_l"
    assert [h.offset_ms for h in goal.scene.heard if h.message == "goal_l_1"][0] < 0
    assert timed.cases[goal.index - 1].play_mode == "play_on"
    modes = sum(a.play_mode == b.play_mode for a, b in zip(timed.cases, untimed.cases, strict=True))
    assert modes >= 3940  # the .lsf rule for referee messages, against the arrival times


def test_a_v7_game_setup_holds_only_what_the_trace_carried(orca):
    timed, _ = orca
    game = json.loads(timed.game)
    assert game["positional"] is True
    assert "allow_mult_default_type" not in game["player_params"]
    assert "kick_off_wait" not in game["server_params"]
    assert game["server_params"]["half_time"] == 150


def test_a_recorded_stretch_keeps_its_clock_stops_and_offsets(orca):
    timed, _ = orca
    seq = episode_stretch(CaseBase((timed,)), timed.id, 740, 800, context=5)
    stopped = [p.clock_stopped for p in seq.problems]
    cases = [c for c in timed.cases if 740 <= c.time <= 800]
    assert sum(stopped[5:]) == sum(c.clock_stopped for c in cases[1:])
    assert [p.see_offset_ms for p in seq.problems[5:]] == [c.see_offset_ms for c in cases]
    cut = episode_stretch(CaseBase((timed,)), timed.id, 740, 800, order="random", seed=3)
    # out of order, no problem follows its predecessor: the clock never stops
    assert sum(p.clock_stopped for p in cut.problems) <= 2


def test_with_recorded_timing_a_cycle_lasts_as_the_recorded_one():
    core = ServerCore()
    cid = _client(core)
    problems = [attrs.evolve(_problem(10 + i), cycle_ms=100.0 + i) for i in range(3)]
    _feed(core, problems, timing="recorded")
    assert [core.begin_cycle(k).length_ms for k in range(4)] == [100.0, 101.0, 102.0, None]
    core2 = ServerCore()
    _client(core2)
    _feed(core2, problems)  # follow: the daemon's own simulator_step
    assert core2.begin_cycle(0).length_ms is None
    assert cid


def test_import_keeps_the_recorded_cycle_lengths(orca):
    timed, untimed = orca
    lengths = [c.cycle_ms for c in timed.cases[:-1]]
    assert all(x is not None for x in lengths) and timed.cases[-1].cycle_ms is None
    mean = sum(lengths) / len(lengths)
    # rcssserver's real cycles run about 1% long (sleep overshoot)
    assert 100.5 < mean < 102.0 and min(lengths) > 90.0 and max(lengths) < 130.0
    assert all(c.cycle_ms is None for c in untimed.cases)


def test_the_first_recorded_cycle_keeps_its_phase_after_the_init_reply(orca):
    timed, untimed = orca
    # ORCA's first sense_body came 70.8 ms after its init reply; later ones by the cycles
    assert timed.cases[0].since_init_ms == pytest.approx(70.8, abs=0.05)
    assert all(b.since_init_ms > a.since_init_ms for a, b in zip(timed.cases, timed.cases[1:], strict=False))
    assert untimed.cases[0].since_init_ms is None
    first = attrs.evolve(_problem(0), since_init_ms=70.8)
    later = attrs.evolve(_problem(0), since_init_ms=30470.8)
    for problems, timing, want in (
        ([first], "recorded", 70.8),
        ([later], "recorded", 70.8),  # within the cycle: the phase against a timer
        ([first], "follow", None),
        ([_problem(0)], "recorded", None),
    ):
        core = ServerCore()  # each case alone
        cid = _client(core, version=7)
        _feed(core, problems, timing=timing)
        got = core.first_phase_ms(cid, 100.0)
        assert got == (None if want is None else pytest.approx(want)), (timing, problems[0])


def _kick_counts(core, cid, n):
    """The sense_body kick counter of n cycles and the one after, the expert kicking in each."""
    kicks = []
    for k in range(n + 1):
        events = _events(core, cid, core.begin_cycle(k))
        kicks.append(next(e for e in events if isinstance(e, SenseBody)).kick)
        if k < n:
            core.receive_dedicated(cid, ADDR, b"(kick 50 0)\0")
    return kicks


def test_a_kick_counts_in_a_cycle_without_a_see_when_the_last_see_had_the_ball_close():
    core = ServerCore()
    cid = _client(core)
    near = Scene((SeenObject("ball", dist=0.4, dir=-10.0),), BodySense(capacity=130600.0))
    blind = Scene(None, BodySense(capacity=130600.0))
    far = Scene((SeenObject("ball", dist=9.0, dir=0.0),), BodySense(capacity=130600.0))
    _feed(core, [Problem(s, 10 + i) for i, s in enumerate((near, blind, far, blind))])
    kicks = _kick_counts(core, cid, 4)
    # near: counts; blind after near: counts; far: does not; blind after far: does not
    assert kicks == [0, 1, 2, 2, 2]


def test_a_kick_runs_where_the_recording_says_it_ran():
    """The observed player kicked, and the next recorded sense_body's counter says whether it
    ran: that decides for the expert's kick, whatever the last see showed (the ball moves
    between sees: in the ORCA game the kick at 701 ran with the ball out of reach at 700's see)."""
    core = ServerCore()
    cid = _client(core)
    far = (SeenObject("ball", dist=3.0, dir=0.0),)

    def p(t, kicks, see=far):
        body = BodySense(capacity=130600.0, counters=(("kick", kicks),))
        return Problem(Scene(see, body), t, "play_on", "target", None, Action("kick", (50.0, 0.0)))

    # recorded: the kick at 11 ran (4 -> 5), the one at 12 did not (5 -> 5); 13 has no next
    _feed(core, [p(10, 4), p(11, 4, None), p(12, 5), p(13, 5)])
    kicks = _kick_counts(core, cid, 4)
    # 10: the recording says it did not run (4 -> 4); 11 ran; 12 did not; 13: the ball is 3 m off
    assert kicks == [0, 0, 1, 1, 1]


def test_a_referee_call_just_before_the_sense_body_stays_before_it():
    """In the ORCA game play_on came 20 us before sense_body 1005 and imports as offset -0.0:
    it must still go out before the sense_body, after the drop_ball before it."""
    core = ServerCore()
    cid = _client(core, version=7)
    heard = (Heard("referee", "drop_ball", offset_ms=-2.2), Heard("referee", "play_on", offset_ms=-0.0))
    _feed(core, [_problem(1004, mode="kick_in_r"), _problem(1005, heard=heard)], timing="recorded")
    core.begin_cycle(0)
    events = _events(core, cid, core.begin_cycle(1), version=7)
    kinds = [(type(e).__name__, getattr(e, "message", None)) for e in events if not isinstance(e, tuple)]
    assert kinds[:3] == [("Hear", "drop_ball"), ("Hear", "play_on"), ("SenseBody", None)]
