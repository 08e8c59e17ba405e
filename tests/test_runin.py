"""The run-in connector (sequences/connecting/runin.py, fakeserver/bridge/runin.py): the target's own
world rewound by the game's physics, so that stepping it forward by rcssserver's rules gives
the target back; rendered as sees rcssserver could send; on the observed helios-base game."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_world import _flag_pairs_error, _scene

from fakeserver.bridge.runin import connect_runin
from sequences.cases.problem import Problem
from sequences.cases.scene import BodySense, Scene, SeenObject
from sequences.connecting.build import case_problem
from sequences.connecting.runin import Physics, advance, as_world, rewind
from sequences.connecting.world import Pose, World, world_of

from paths import DATA


def _world(ball_xy, ball_v, mate_xy, mate_v, self_v=(0.0, 0.0)) -> World:
    return World(
        Pose(0.0, 0.0, 0.0, 0.0),
        self_v,
        (SeenObject("ball"), SeenObject("player", team="A", unum=2)),
        np.array([ball_xy, mate_xy], float),
        np.array([ball_v, mate_v], float),
        np.array([np.nan, 10.0]),
        BodySense(),
    )


def _forward(pos, vel, decay):
    """rcssserver's step for an object nothing accelerates: pos += vel; vel *= decay."""
    return pos + vel, vel * decay


speeds = st.floats(-1.2, 1.2)


@settings(max_examples=200, deadline=None)
@given(st.floats(-50, 50), st.floats(-30, 30), speeds, speeds, st.integers(1, 8))
def test_a_free_ball_rewound_rolls_back_into_the_target(x, y, vx, vy, n):
    ph = Physics()
    end = _world((x, y), (vx, vy), (0.0, 0.0), (0.0, 0.0))
    run = rewind(end, n, ph)
    assert len(run) == n
    # a cycle back it had more speed (the decay), never more than ball_speed_max
    speeds_back = [math.hypot(*s.vel[0]) for s in run]
    assert all(s <= ph.ball_speed_max + 1e-9 for s in speeds_back)
    assert speeds_back == sorted(speeds_back, reverse=True)
    if max(speeds_back) < ph.ball_speed_max - 1e-9:  # never capped: the game's steps give the end back
        pos, vel = run[0].xy[0], run[0].vel[0]
        for s in [*run[1:], None]:
            pos, vel = _forward(pos, vel, ph.ball_decay)
            want = (s.xy[0], s.vel[0]) if s is not None else ((x, y), (vx, vy))
            assert np.allclose(pos, want[0], atol=1e-9) and np.allclose(vel, want[1], atol=1e-9)


def test_players_keep_dashing_and_the_observer_too():
    ph = Physics(player_decay=0.4, player_speed_max=1.05, own_decay=0.5, own_speed_max=1.2)
    end = _world((5.0, 5.0), (0.0, 0.0), (10.0, 0.0), (0.3, -0.2), self_v=(0.4, 0.0))
    run = rewind(end, 3, ph)
    moved = np.array([0.3, -0.2]) / 0.4  # 0.9 m a cycle, within 1.05
    for k, s in enumerate(run[::-1], start=1):
        assert np.allclose(s.xy[1], np.array([10.0, 0.0]) - k * moved)
        assert np.allclose(s.vel[1], (0.3, -0.2))  # seen with the velocity it holds
        assert s.pose.x == pytest.approx(-k * 0.8) and s.pose.y == pytest.approx(0.0)
        assert np.allclose(s.xy[0], (5.0, 5.0))  # a ball at rest stays
        assert s.sense == end.sense and s.body[1] == 10.0
    fast = rewind(_world((0, 0), (0, 0), (0, 0), (0.8, 0.0)), 1, ph)[0]
    assert np.allclose(fast.xy[1], (-1.05, 0.0))  # 2 m a cycle is more than the top speed
    assert rewind(end, 0, ph) == [] and as_world(run[0]).xy is run[0].xy
    with pytest.raises(ValueError):
        rewind(end, -1, ph)


def test_the_physics_come_from_the_observed_games_setup():
    game = {
        "server_params": {"ball_decay": 0.9, "ball_speed_max": 2.7, "player_decay": 0.45},
        "player_types": [{"id": 0, "player_decay": 0.4}, {"id": 3, "player_decay": 0.5, "player_speed_max": 1.1}],
        "change_player_types": [[7, 3], [2, 0]],
    }
    ph = Physics.from_game(game, unum=7)
    assert (ph.ball_decay, ph.ball_speed_max, ph.player_decay) == (0.9, 2.7, 0.45)
    assert (ph.own_decay, ph.own_speed_max) == (0.5, 1.1)
    assert Physics.from_game(game, unum=9).own_decay == 0.4 and Physics.from_game(None) == Physics()


def test_the_run_in_ends_in_the_targets_world_and_every_step_is_a_real_see():
    start = Problem(_scene(-20.0, 10.0, 0.0, ball=(-10.0, 8.0)), role="context")
    end = Problem(_scene(0.0, 0.0, 20.0, ball=(8.0, 3.0), players=[("A", 2, (10.0, -2.0))]))
    steps = connect_runin(start, end, 0.05, n=4)
    assert steps and all(p.role == "connecting" and p.time == end.time for p in steps)
    assert all(_flag_pairs_error(p.scene) == 0.0 for p in steps)
    b = world_of(end.scene)
    last = world_of(steps[-1].scene)
    # a cycle before the target, the observer where its motion puts it (at rest here), the ball too
    assert math.hypot(last.pose.x - b.pose.x, last.pose.y - b.pose.y) < 0.5
    assert abs(last.pose.body - b.pose.body) < 1.5
    # without a localisable start: only the run-in; without a see at the end: nothing
    lost = Problem(Scene(None, BodySense()), role="context")
    assert len(connect_runin(lost, end, 0.05, n=4)) == 4
    assert connect_runin(start, lost, 0.05) == []


@pytest.fixture(scope="module")
def helios_cb():
    from fakeserver.bridge.importer import import_any

    cb, _reports = import_any([str(DATA / "helios_base_l_7.jsonl.gz")])
    return cb


def test_the_observed_helios_game_runs_in_consistently(helios_cb):
    """On the recorded game: each run-in's last step and the target agree on the ball as the
    game's physics say (the target's ball a cycle after the last step's, give or take the
    quantisation), and every step is a see rcssserver could send."""
    from fakeserver.bridge.connecting import connector_for

    cases = [c for c in helios_cb.episodes[0].cases[300:1100] if c.scene.objects]
    medians = {}
    for method in ("runin", "world"):
        connector = connector_for(method, helios_cb)
        assert connector.method == method
        made, errors = 0, []
        for i in range(0, len(cases) - 8, 23):
            end = case_problem(cases[i + 8])
            steps = connector(case_problem(cases[i], "context"), end, 0.05)
            if not steps:
                continue
            made += 1
            assert all(_flag_pairs_error(p.scene) == 0.0 for p in steps)
            b, w = world_of(end.scene), world_of(steps[-1].scene)
            bi = [k for k, o in enumerate(b.objects) if o.kind == "ball"]
            wi = [k for k, o in enumerate(w.objects) if o.kind == "ball"] if w is not None else []
            if bi and wi and math.hypot(*b.vel[bi[0]]) < 2.0:
                # where the last step's ball rolls in a cycle, against the target's ball
                ahead = w.xy[wi[0]] + b.vel[bi[0]] / 0.94
                errors.append(float(np.hypot(*(ahead - b.xy[bi[0]]))))
        assert made >= 20 and len(errors) >= 10
        medians[method] = float(np.median(errors))
    assert medians["runin"] < 0.5  # within the see's quantisation of both balls
    assert medians["world"] > 2 * medians["runin"]  # the walk arrives from elsewhere


def test_with_the_cycles_known_the_bridge_takes_as_many_steps_as_passed():
    start = Problem(_scene(-20.0, 10.0, 0.0, ball=(-10.0, 8.0)), role="context")
    end = Problem(_scene(-18.0, 9.0, 10.0, ball=(-8.0, 7.0)))
    for cycles in (1, 2, 3, 5, 6, 12):
        steps = connect_runin(start, end, 0.05, n=4, cycles=cycles)
        assert len(steps) == cycles - 1
        assert all(_flag_pairs_error(p.scene) == 0.0 for p in steps)
    free = connect_runin(start, end, 0.05, n=4)
    assert len(free) >= 4  # the walk's own count, then the run-in
    with pytest.raises(ValueError):
        connect_runin(start, end, 0.05, cycles=0)
    # an end without a see: the start's world runs on through the cycles known
    blind = Problem(Scene(None, BodySense()))
    assert connect_runin(start, blind, 0.05) == []
    on = connect_runin(start, blind, 0.05, cycles=4)
    assert len(on) == 3
    balls = [next(o for o in p.scene.objects if o.kind == "ball") for p in on]
    assert all(b.dist == balls[0].dist for b in balls)  # a ball at rest stays at rest


def _ball(w):
    k = [i for i, o in enumerate(w.objects) if o.kind == "ball"][0]
    return w.xy[k], w.vel[k]


def test_the_start_runs_on_by_the_games_steps():
    ph = Physics()
    a = _world((0.0, 0.0), (0.8, -0.3), (10.0, 0.0), (0.2, 0.1), self_v=(0.1, 0.0))
    run = advance(a, 3, ph)
    pos, vel = a.xy[0].copy(), a.vel[0].copy()
    for k, s in enumerate(run, start=1):
        pos, vel = _forward(pos, vel, ph.ball_decay)
        assert np.allclose(s.xy[0], pos) and np.allclose(s.vel[0], vel)
        assert np.allclose(s.xy[1], np.array([10.0, 0.0]) + k * np.array([0.2, 0.1]) / ph.player_decay)
        assert s.pose.x == pytest.approx(k * 0.1 / ph.own_decay)
    # and rewinding what it ran to gives the start back
    end = as_world(run[-1])
    assert np.allclose(rewind(end, 3, ph)[0].xy[0], a.xy[0])
    with pytest.raises(ValueError):
        advance(a, -1, ph)


def test_the_connecting_design_gives_the_runin_the_cycles_that_passed(helios_cb):
    from fakeserver.bridge.connecting import connector_for
    from sequences.experiments import designs as X

    trials = X.connecting_trials(helios_cb, runs=1, per_run=30, seed=1, connector=connector_for("runin", helios_cb))
    exact = shown = blind = 0
    for t in trials:
        if t.condition != "with":
            continue
        extra = dict(t.sequence.header.extra)
        assert extra["method"] == "runin"
        problems = t.sequence.problems
        ep, idx = t.sequence.header.target.rsplit(":", 1)
        cases = helios_cb.episode(ep).cases
        kept = int(idx) - extra["removed"] - 1  # the case before the gap
        seen = next(j for j in range(kept, kept - 20, -1) if cases[j].scene.objects is not None or j == kept - 19)
        after = len(problems) - 1 - extra["connecting"]  # the real cases shown before the bridge
        assert [p.role for p in problems[after : len(problems) - 1]] == ["connecting"] * extra["connecting"]
        blind += cases[int(idx)].scene.objects is None  # the start's world runs on to it
        shown += 1
        exact += extra["connecting"] == int(idx) - seen - 1
    assert shown == 30 and blind >= 5 and exact >= shown - 2  # but ends that cannot be localised


def test_the_commands_take_the_runin_method(tmp_path, helios_cb):
    """connect --method runin and sequence --cut --connect --method runin: the headers say
    so, every connecting problem is a see rcssserver could send, and the cut's gaps get as
    many steps as they had cycles where their ends have a see."""
    import attrs

    from fakeserver.commands.cli import main
    from sequences.cases.case import CaseBase, Episode, write_casebase
    from sequences.cases.problem import Sequence, SequenceHeader
    from sequences.cases.seqfile import read_sequences, write_sequences

    e = helios_cb.episodes[0]
    kept = tuple(attrs.evolve(c, index=i) for i, c in enumerate(e.cases[300:700]))
    small = CaseBase((Episode(e.id, kept, e.team, e.side, e.unum, e.version, e.source, game=e.game),))
    write_casebase(tmp_path / "cb.jsonl", small)
    targets = [c for c in e.cases[900:1000] if c.scene.objects][:3]
    write_sequences(
        tmp_path / "poi.jsonl",
        [Sequence(SequenceHeader(f"t{k}", team=e.team), (case_problem(c),)) for k, c in enumerate(targets)],
    )
    out = tmp_path / "c.jsonl"
    assert main(["connect", "--case-base", str(tmp_path / "cb.jsonl"), "--problems", str(tmp_path / "poi.jsonl"),
                 "--method", "runin", "-o", str(out)]) == 0
    seqs = read_sequences(out)
    assert len(seqs) == 3 and {dict(s.header.extra)["method"] for s in seqs} == {"runin"}
    steps = [p for s in seqs for p in s.problems if p.role == "connecting"]
    assert len(steps) >= 12 and all(_flag_pairs_error(p.scene) == 0.0 for p in steps)
    out = tmp_path / "stretch.jsonl"
    assert main(["sequence", "--case-base", str(tmp_path / "cb.jsonl"), "--episode", e.id, "--from", str(kept[0].time),
                 "--to", str(kept[200].time), "--cut", "3", "--every", "6", "--connect", "--method", "runin",
                 "-o", str(out)]) == 0  # fmt: skip
    (seq,) = read_sequences(out)
    bridged = [p for p in seq.problems if p.role == "connecting"]
    assert bridged and all(_flag_pairs_error(p.scene) == 0.0 for p in bridged)
    # 3 of every 6 cut: a gap with a see at both ends is bridged by 3 steps or more (the cut
    # ones, and those back to the last kept case with a see)
    runs, n = [], 0
    for p in seq.problems:
        if p.role == "connecting":
            n += 1
        elif n:
            runs.append(n)
            n = 0
    assert runs and min(runs) >= 3
