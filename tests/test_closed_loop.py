"""Closed-loop connecting steps (``--method closed``): the daemon moves the observer by the
expert's own commands through the run-in and shows each step's world from where they took
it (``sequences.connecting.closed``; the core's ``Presenter.loop``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fakeserver.bridge.importer import import_trace
from fakeserver.bridge.render import body_sense, seen_objects
from fakeserver.bridge.runin import connect_runin
from fakeserver.core.compiled import compile_sequences
from fakeserver.core.servercore import Opened, Send, ServerCore
from fakeserver.protocol import ClientConnection, Init, See, SenseBody
from sequences.cases.problem import Action, Sequence, SequenceHeader, WorldScript
from sequences.cases.scene import BodySense, Scene, SeenObject
from sequences.cases.seqfile import (
    SequenceFileError,
    Where,
    problem_from_json,
    problem_to_json,
    sequence_to_lines,
)
from sequences.connecting import closed
from sequences.connecting.build import case_problem, case_problems
from sequences.connecting.physics import BodyParams
from sequences.connecting.runin import Physics
from sequences.connecting.world import localise

ADDR = ("127.0.0.1", 40011)
P = BodyParams()


def _script(x=0.0, y=0.0, head=0.0, neck=0.0, ball=(0.7, 0.0)):
    return WorldScript(
        (x, y, head, neck), (0.0, 0.0),
        (SeenObject("ball", dist=1.0, dir=0.0), SeenObject("player", team="opp", unum=3, dist=5.0, dir=10.0)),
        (ball, (10.0, 5.0)), ((0.0, 0.0), (0.2, 0.0)), (None, 90.0),
    )  # fmt: skip


def test_the_loop_begins_at_the_plan_and_moves_by_the_commands():
    script = _script(head=30.0, neck=10.0)
    sense = BodySense(stamina=7000.0, capacity=130600.0, speed_dir=0.0, head_angle=10.0)
    loop = closed.begin(script, sense, P)
    first = closed.view(loop, script, sense)
    assert (first.pose.x, first.pose.y, first.pose.head, first.pose.neck) == pytest.approx((0.0, 0.0, 30.0, 10.0))
    # a full dash along the body (20 degrees): 0.6 m, the velocity after the decay 0.24
    moved = closed.after(loop, Action("dash", (100.0,)), script, P)
    st = closed.view(moved, script, sense)
    assert (st.pose.x, st.pose.y) == pytest.approx((0.6 * np.cos(np.radians(20)), 0.6 * np.sin(np.radians(20))))
    assert st.sense.speed == 0.24 and st.sense.stamina == pytest.approx(7000 - 100 + 45)
    assert st.sense.speed_dir == -10.0 and st.sense.head_angle == 10.0  # the motion relative to the head
    assert closed.offset(moved, *script.pose[:2]) == pytest.approx(0.6)
    # a turn_neck with the body command
    looked = closed.after(moved, Action("turn", (40.0,), (("turn_neck", (-30.0,)),)), script, P)
    assert closed.view(looked, script, sense).pose.neck == pytest.approx(-20.0)
    assert closed.view(looked, script, sense).pose.body == pytest.approx(20.0 + 40.0 / (1 + 5 * 0.24))


def test_a_kick_takes_the_ball_off_its_course_only_where_it_reaches_it():
    sense = BodySense(capacity=130600.0)
    near = _script(ball=(0.7, 0.0))
    loop = closed.after(closed.begin(near, sense, P), Action("kick", (100.0, 0.0)), near, P)
    assert loop.kicks == 1 and float(loop.ball.x[0]) > 2.0
    later = closed.view(loop, _script(ball=(0.7, 0.0)), sense)
    assert later.xy[0][0] == pytest.approx(float(loop.ball.x[0]))  # shown where it was kicked to
    far = _script(ball=(3.0, 0.0))
    missed = closed.after(closed.begin(far, sense, P), Action("kick", (100.0, 0.0)), far, P)
    assert missed.ball is None and missed.kicks == 0
    assert closed.view(missed, far, sense).xy[0][0] == pytest.approx(3.0)  # on its course


def test_a_world_script_goes_through_the_sequence_file():
    from sequences.cases.problem import Problem

    p = Problem(Scene((), BodySense()), 10, role="connecting", world=_script(1.5, -2.0, 45.0, 20.0))
    obj = json.loads(json.dumps(problem_to_json(p, 3)))
    back = problem_from_json(obj, Where("f.jsonl", 4), 3)
    assert back == p
    obj["world"]["xy"] = [[1.0, 2.0]]
    with pytest.raises(SequenceFileError, match=r"f\.jsonl.*4.*problems\[3\]\.world\.xy"):
        problem_from_json(obj, Where("f.jsonl", 4), 3)


@pytest.fixture(scope="module")
def helios():
    episode, _ = import_trace(__import__("pathlib").Path(__file__).parents[2] / "shared" / "data" / "helios_base_l_7.jsonl.gz")
    return episode


def _pair(episode, gap=6):
    """A target in play_on with a see, and the case ``gap`` cycles before it with one."""
    cases = list(episode.cases)
    for i in range(400, len(cases)):
        t, s = cases[i], cases[i - gap]
        if (t.play_mode == s.play_mode == "play_on" and t.scene.objects is not None
                and s.scene.objects is not None and t.time - s.time == gap):
            return cases, i - gap, i
    raise AssertionError("no pair")


def _loop_sequence(episode):
    cases, a, b = _pair(episode)
    game = json.loads(episode.game)
    steps = connect_runin(
        case_problem(cases[a], "context"), case_problem(cases[b]), 0.05, version=episode.version,
        physics=Physics.from_game(game, episode.unum), cycles=b - a, closed=True,
    )  # fmt: skip
    header = SequenceHeader("loop", team=episode.team, side=episode.side, unum=episode.unum,
                            version=episode.version, extra=(("game", game),))  # fmt: skip
    problems = (*case_problems(cases[a - 3 : a + 1], "context"), *steps, case_problem(cases[b], "target"))
    return Sequence(header, problems), steps


def test_the_run_in_steps_carry_their_world(helios):
    seq, steps = _loop_sequence(helios)
    looped = [p for p in steps if p.world is not None]
    assert len(looped) == 4 and steps[-4:] == looped  # the run-in's, the walk before them not
    for p in looped:  # the world is the step's own: localising what it shows gives its pose
        pose = localise(p.scene)
        assert np.hypot(pose.x - p.world.pose[0], pose.y - p.world.pose[1]) < 0.5


def _present(seq, version):
    """The sequence presented to one client that dashes flat out every cycle: the core, what
    the client was shown each cycle (see, sense_body), the case records by step."""
    core = ServerCore()
    conn = ClientConnection(version)
    got = core.receive_init_port(ADDR, conn.send(Init(seq.header.team, float(version))))
    cid = next(o.client for o in got.outputs if isinstance(o, Opened))
    feed = core.queue.new(seq, "test", None)
    core.queue.enqueue(feed)
    shown = []  # (see, sense_body) each cycle
    records = []
    for k in range(len(seq.problems) + 2):
        cycle = core.begin_cycle(k)
        records += cycle.records
        msgs = [conn.receive_datagram(s.data) for s in cycle.sends if isinstance(s, Send) and s.client == cid]
        for due in cycle.later:
            m = core.later_message(due.client, due.kind, due.index)
            if m is not None:
                msgs.append(conn.receive_datagram(m.data))
        see = next((m for m in msgs if isinstance(m, See)), None)
        body = next((m for m in msgs if isinstance(m, SenseBody)), None)
        shown.append((see, body))
        core.receive_dedicated(cid, ADDR, b"(dash 100)\0")  # the expert runs flat out
    by_step = {core.case_record(r).step: core.case_record(r) for r in records if hasattr(r, "step")}
    return core, shown, records, by_step


@pytest.mark.parametrize("compiled", [False, True])
def test_the_daemon_shows_each_closed_step_from_where_the_experts_dashes_took_it(helios, compiled, tmp_path):
    seq, steps = _loop_sequence(helios)
    if compiled:
        (seq,) = compile_sequences([(seq, list(sequence_to_lines(seq))[1:])], str(tmp_path / "c"), {helios.version})
    core, shown, records, by_step = _present(seq, helios.version)
    first = len(seq.problems) - 5  # the first closed step
    params = BodyParams.from_game(dict(seq.header.extra)["game"], seq.header.unum)
    # the loop's own prediction, step by step, from its first step's plan
    sense = seq.problems[first].scene.body
    loop = closed.begin(seq.problems[first].world, sense, params)
    sees = 0
    for j in range(first, first + 4):
        rec = by_step[j]
        assert rec.problem.world == seq.problems[j].world  # the record says what was shown, and its plan
        want = closed.view(loop, seq.problems[j].world, sense)
        pose = localise(rec.problem.scene)
        assert np.hypot(pose.x - want.pose.x, pose.y - want.pose.y) < 0.4
        assert rec.observer == pytest.approx(closed.offset(loop, *seq.problems[j].world.pose[:2]), abs=1e-3)
        see, sb = next(s for s in shown if s[1] is not None and s[1].time == rec.cycle)
        if see is not None:  # normal view on synch see: a see every other cycle
            sees += 1
            assert seen_objects(see) == rec.problem.scene.objects  # the wire says what the record says
        assert body_sense(sb).speed == rec.problem.scene.body.speed == want.sense.speed
        loop = closed.after(loop, Action("dash", (100.0,)), seq.problems[j].world, params)
    assert sees >= 2
    # dashing, the observer ran ahead of the plan: the offsets grow
    offsets = [by_step[j].observer for j in range(first, first + 4)]
    assert offsets[0] == 0.0 and offsets == sorted(offsets) and offsets[-1] > 0.3
    target = by_step[len(seq.problems) - 1]
    assert target.role == "target" and target.observer > offsets[-1]
    # the target as recorded: its record's line holds the problem of the file
    (target_line,) = [line for kind, line in core.record_lines([r for r in records if getattr(r, "step", -1) == target.step])]
    assert json.loads(target_line)["problem"]["see"] == json.loads(json.dumps(problem_to_json(seq.problems[-1], 0)))["see"]
    assert json.loads(target_line)["observer"] == pytest.approx(target.observer, abs=1e-4)
    assert all(by_step[j].observer is None for j in range(first))  # before the loop: as made


@pytest.mark.parametrize("tolerance", [0.0, 50.0])
def test_the_target_is_shown_from_the_loops_observer_within_the_tolerance(helios, tolerance):
    import attrs

    seq, _ = _loop_sequence(helios)
    seq = attrs.evolve(seq, header=attrs.evolve(seq.header, extra=(*seq.header.extra, ("loop_target", tolerance))))
    _core, _shown, _records, by_step = _present(seq, helios.version)
    target = by_step[len(seq.problems) - 1]
    assert target.observer > 0.3  # the dashes took it off the recorded place
    if tolerance == 0.0:  # too far: as recorded
        assert target.problem.scene == seq.problems[-1].scene and target.problem.world is None
        return
    # the target's own world, seen from where the loop's observer stands: localising what it
    # was shown puts the observer there, not at the recorded place
    recorded = localise(seq.problems[-1].scene)
    pose = localise(target.problem.scene)
    assert target.problem.world is not None
    assert np.hypot(pose.x - recorded.x, pose.y - recorded.y) == pytest.approx(target.observer, abs=0.35)
    assert target.problem.scene.objects != seq.problems[-1].scene.objects  # seen from elsewhere
    assert target.problem.scene.body.speed != seq.problems[-1].scene.body.speed  # its own motion
    assert target.answer == seq.problems[-1].answer  # scored as before


def test_the_closed_run_in_keeps_what_the_target_does_not_see_moving_on():
    from sequences.connecting.runin import advance, rewind, with_unseen
    from sequences.connecting.world import Pose, World

    ball = SeenObject("ball", dist=1.0, dir=0.0)
    mate = SeenObject("player", team="T", unum=9, dist=5.0, dir=10.0)
    behind = SeenObject("player", team="O", unum=4, dist=8.0, dir=170.0)
    sense = BodySense()

    def world(objects, xy, vel):
        n = len(objects)
        return World(Pose(0.0, 0.0, 0.0), (0.0, 0.0), tuple(objects), np.array(xy, float).reshape(n, 2),
                     np.array(vel, float).reshape(n, 2), np.full(n, np.nan), sense)  # fmt: skip

    start = world([ball, mate, behind], [[1, 0], [5, 1], [-8, 0]], [[0.5, 0], [0.1, 0], [0.2, 0.1]])
    end = world([ball, mate], [[4, 0], [6, 1]], [[0.4, 0], [0.1, 0]])
    run = rewind(end, 3)
    got = with_unseen(run, start, end, first=5)
    later = advance(start, 7)
    for k, st in enumerate(got):
        assert st.objects == (ball, mate, behind)  # the target's two, and the one behind
        assert np.allclose(st.xy[:2], run[k].xy)  # the target's as rewound
        assert np.allclose(st.xy[2], later[5 + k - 1].xy[2])  # the other moved on to that cycle
    assert with_unseen(run, end, end, first=5) == run  # nothing unseen: the run-in as it was


def test_a_pulled_loop_is_shown_on_its_way_to_the_plan_with_its_own_motion():
    script = _script(x=2.0, y=1.0, head=90.0, neck=0.0)
    sense = BodySense(capacity=130600.0, speed_dir=0.0, head_angle=0.0)
    loop = closed.after(closed.begin(_script(), sense, P), Action("dash", (100.0,)), _script(), P)
    free, half, full = (closed.view(loop, script, sense, pull) for pull in (0.0, 0.5, 1.0))
    assert (free.pose.x, free.pose.y) == pytest.approx((0.6, 0.0))
    assert (half.pose.x, half.pose.y, half.pose.body) == pytest.approx((1.3, 0.5, 45.0))
    assert (full.pose.x, full.pose.y, full.pose.body) == pytest.approx((2.0, 1.0, 90.0))
    assert free.sense.speed == half.sense.speed == full.sense.speed == 0.24  # its own motion


def test_a_pulled_loop_arrives_where_the_plan_does(helios):
    import attrs

    seq, _ = _loop_sequence(helios)
    seq = attrs.evolve(seq, header=attrs.evolve(seq.header, extra=(*seq.header.extra, ("loop_pull", 1.0))))
    _core, _shown, _records, by_step = _present(seq, helios.version)
    first = len(seq.problems) - 5
    last = by_step[first + 3]
    pose = localise(last.problem.scene)
    plan = seq.problems[first + 3].world.pose
    assert np.hypot(pose.x - plan[0], pose.y - plan[1]) < 0.4  # shown where the plan puts it
    assert last.observer > 0.3  # while the loop's own observer ran ahead
