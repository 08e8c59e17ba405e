"""World-consistent connectors (issue #15): localisation gets a rendered world back within
rcssserver's quantisation; every connecting problem of the world method is a see rcssserver
could send (all flag pairs at the field's distances, within the quantisation), where
Algorithm 1's steps drift; each step is physically possible; the observed helios-base game's
problems connect end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from fakeserver.bridge.view import see_from
from fakeserver.bridge.world import connect_world, guess_synch_see, render_step
from sequences.cases.problem import Problem
from sequences.cases.scene import BodySense, Scene, SeenObject
from sequences.connecting.connectors import connectors
from sequences.connecting.world import Limits, landmark_xy, localise, walk, world_of

from paths import DATA


@pytest.fixture(scope="module")
def helios_cb():
    from fakeserver.bridge.importer import import_any

    cb, _reports = import_any([str(DATA / "helios_base_l_7.jsonl.gz")])
    return cb


def _flag_pairs_error(scene: Scene) -> float:
    """The largest excess of a seen flag pair's distance over the field's, beyond what the
    quantisation of both can explain (m); 0 for a see rcssserver could send."""
    seen = [(landmark_xy(o), o) for o in scene.objects or () if o.dist is not None]
    seen = [(np.array(xy), o) for xy, o in seen if xy is not None]
    worst = 0.0
    for i in range(len(seen)):
        for j in range(i + 1, len(seen)):
            (fa, a), (fb, b) = seen[i], seen[j]
            pa = a.dist * np.array([math.cos(math.radians(a.dir)), math.sin(math.radians(a.dir))])
            pb = b.dist * np.array([math.cos(math.radians(b.dir)), math.sin(math.radians(b.dir))])
            seen_d, true_d = float(np.linalg.norm(pa - pb)), float(np.linalg.norm(fa - fb))
            # distance: log steps of 0.01 and a 0.1 m rounding each; direction: half a degree each
            slack = sum(0.006 * o.dist + 0.06 + o.dist * math.radians(0.5) for o in (a, b))
            worst = max(worst, abs(seen_d - true_d) - slack)
    return worst


def _scene(x, y, body, neck=0.0, view="normal", ball=None, players=(), synch=True) -> Scene:
    objs = list(see_from(x, y, body, neck, version=19, view_width=view, synch_see=synch))
    sense = BodySense(view_width=view, head_angle=float(neck), speed=0.0, speed_dir=0.0)
    step_objects, xy = [], []
    if ball is not None:
        step_objects.append(SeenObject("ball"))
        xy.append(ball)
    for team, unum, pos in players:
        step_objects.append(SeenObject("player", team=team, unum=unum))
        xy.append(pos)
    if step_objects:
        from sequences.connecting.world import Pose, Step

        st_ = Step(
            Pose(x, y, body + neck, neck),
            (0.0, 0.0),
            tuple(step_objects),
            np.array(xy, float),
            np.zeros((len(xy), 2)),
            np.full(len(xy), np.nan),
            sense,
        )
        return render_step(st_, 19, synch)
    return Scene(tuple(objs), sense)


@settings(max_examples=200, deadline=None)
@example(-26.875, -26.875, -70.75, -90.0, "narrow", False)  # three bunched flags: 1.9 deg off
@given(
    st.floats(-52, 52),
    st.floats(-34, 34),
    st.floats(-180, 180),
    st.floats(-90, 90),
    st.sampled_from(["narrow", "normal", "wide"]),
    st.booleans(),
)
def test_localising_a_rendered_world_gets_it_back(x, y, body, neck, view, synch):
    neck = float(round(neck))
    scene = _scene(x, y, body, neck, view, synch=synch)
    pose = localise(scene)
    # two flags a few degrees apart fix a pose only loosely: three or more, as a cone shows
    assume(pose is not None and pose.flags >= 3)
    # within what the quantisation leaves of the flags' positions: the worst flag's error,
    # twice (flags bunched in a narrow cone fix the pose along it less well than each flag)
    bound = max(
        0.006 * o.dist + 0.06 + o.dist * math.radians(0.5)
        for o in scene.objects
        if landmark_xy(o) is not None and o.dist is not None
    )
    off = math.hypot(pose.x - x, pose.y - y)
    assert off <= max(0.6, 2 * bound)
    # the heading is as good as the position leaves it: each flag's bearing from where the
    # pose is, so a position ``off`` turns it by up to off / distance (three bunched flags
    # 26-31 m away in a narrow cone, 0.9 m off: 1.9 degrees), and the whole-degree
    # directions by a degree at most
    nearest = min(o.dist for o in scene.objects if landmark_xy(o) is not None and (o.dist or 0.0) >= 1.0)
    turn = 1.0 + math.degrees(off / nearest)
    assert abs((pose.head - (body + neck) + 180) % 360 - 180) < turn
    assert abs((pose.body - body + 180) % 360 - 180) < turn
    assert _flag_pairs_error(scene) == 0.0


def test_the_ball_and_players_are_placed_on_the_field():
    scene = _scene(
        -10.0,
        5.0,
        30.0,
        0.0,
        "wide",
        ball=(0.0, 8.0),
        players=[("A", 4, (-5.0, 10.0)), ("B", 9, (3.0, 15.0))],
    )
    world = world_of(scene)
    kinds = [o.kind for o in world.objects]
    assert kinds == ["ball", "player", "player"]
    for got, want in zip(world.xy, [(0.0, 8.0), (-5.0, 10.0), (3.0, 15.0)], strict=True):
        # moving objects' distances are quantised in log steps of 0.1: about 5% of them
        d = math.hypot(want[0] + 10.0, want[1] - 5.0)
        assert math.hypot(*(got - np.array(want))) < 0.6 + 0.06 * d
    # identity by distance: the unum within 20 m, the team within 40 m
    near = [o for o in scene.objects if o.kind == "player"]
    assert {(o.team, o.unum) for o in near} == {("A", 4), ("B", 9)}
    far = _scene(-10.0, 5.0, 30.0, 0.0, "wide", players=[("B", 9, (20.0, 25.0))])
    (p,) = [o for o in far.objects if o.kind == "player"]
    assert p.team == "B" and p.unum is None


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-45, 45),
    st.floats(-28, 28),
    st.floats(-180, 180),
    st.floats(-45, 45),
    st.floats(-28, 28),
    st.floats(-180, 180),
    st.floats(0.02, 0.2),
)
def test_every_world_step_is_a_see_rcssserver_could_send_and_physically_possible(
    x0, y0, b0, x1, y1, b1, alpha
):
    start = Problem(
        _scene(x0, y0, b0, ball=(x0 + 5, y0), players=[("A", 2, (x0 - 4, y0 + 6))]),
        10,
        role="context",
    )
    end = Problem(
        _scene(x1, y1, b1, ball=(x1 + 2, y1 - 1), players=[("A", 2, (x1 + 3, y1 + 3))]), 30
    )
    assume(localise(start.scene) is not None and localise(end.scene) is not None)
    steps = connect_world(start, end, alpha)
    limits = Limits(alpha=alpha)
    poses = [localise(start.scene)] + [localise(p.scene) for p in steps] + [localise(end.scene)]
    assume(all(p is not None for p in poses))
    for p in steps:
        assert p.role == "connecting" and _flag_pairs_error(p.scene) == 0.0
    # consecutive poses: a player's top speed (or alpha of the range) and a turn, give or
    # take what localisation recovers of them
    for a, b in zip(poses, poses[1:], strict=False):
        assert math.hypot(b.x - a.x, b.y - a.y) <= limits.position("self") + 1.2
        assert abs((b.body - a.body + 180) % 360 - 180) <= limits.angle() + 3.0


def test_algorithm_1_lets_flags_drift_apart_and_the_world_walk_does_not():
    start = Problem(_scene(-30.0, -10.0, 10.0), 10, role="context")
    end = Problem(_scene(20.0, 15.0, 150.0), 40)
    stimulus = connectors(start, end, 0.05).problems()[:-1]
    world = connect_world(start, end, 0.05)
    assert max(_flag_pairs_error(p.scene) for p in stimulus) > 5.0
    assert max(_flag_pairs_error(p.scene) for p in world) == 0.0
    assert len(world) == len(walk(world_of(start.scene), world_of(end.scene), Limits(alpha=0.05)))


def test_unlocalisable_problems_are_said_so():
    lone = Problem(Scene((SeenObject("flag", ("c",), dist=10.0, dir=0.0),), BodySense()))
    full = Problem(_scene(0.0, 0.0, 0.0))
    assert connect_world(lone, full) is None and connect_world(full, lone) is None
    blind = Problem(Scene(None, BodySense()))  # a cycle without a see: no world to walk
    assert connect_world(blind, full) == [] and connect_world(full, blind) == []


def test_synch_see_is_told_from_the_cone():
    assert guess_synch_see(_scene(0.0, 0.0, 0.0, view="normal", synch=True))
    assert not guess_synch_see(_scene(0.0, 0.0, 0.0, view="normal", synch=False))


@pytest.mark.parametrize("gap", [3, 10])
def test_the_observed_helios_game_connects_through_the_world(helios_cb, gap):
    from sequences.connecting.build import case_problem

    cases = [c for c in helios_cb.episodes[0].cases[300:1100] if c.scene.objects]
    worst, made, steps_seen = 0.0, 0, 0
    for i in range(0, len(cases) - gap, 37):
        steps = connect_world(case_problem(cases[i], "context"), case_problem(cases[i + gap]), 0.05)
        if steps is None:
            continue
        made += 1
        steps_seen += len(steps)
        worst = max([worst, *(_flag_pairs_error(p.scene) for p in steps)])
    assert made >= 8 and steps_seen > 0 and worst == 0.0


def test_the_commands_take_the_world_method(tmp_path, helios_cb):
    """connect --method world and sequence --connect --method world: the connecting problems
    are the world walk's (every flag pair at the field's distances), the headers say so."""
    from fakeserver.commands.cli import main
    from sequences.cases.case import CaseBase, Episode, write_casebase
    from sequences.cases.problem import Sequence, SequenceHeader
    from sequences.cases.seqfile import read_sequences, write_sequences

    e = helios_cb.episodes[0]
    import attrs

    kept = tuple(attrs.evolve(c, index=i) for i, c in enumerate(e.cases[300:700]))
    small = CaseBase((Episode(e.id, kept, e.team, e.side, e.unum, e.version, e.source),))
    write_casebase(tmp_path / "cb.jsonl", small)
    targets = [c for c in e.cases[900:1000] if c.scene.objects][:3]
    from sequences.connecting.build import case_problem

    write_sequences(
        tmp_path / "poi.jsonl",
        [Sequence(SequenceHeader(f"t{k}", team=e.team), (case_problem(c),)) for k, c in enumerate(targets)],
    )
    for method in ("stimulus", "world"):
        out = tmp_path / f"c-{method}.jsonl"
        assert main(["connect", "--case-base", str(tmp_path / "cb.jsonl"), "--problems", str(tmp_path / "poi.jsonl"),
                     "--method", method, "-o", str(out)]) == 0
        seqs = read_sequences(out)
        assert len(seqs) == 3 and {dict(s.header.extra)["method"] for s in seqs} == {method}
        steps = [p for s in seqs for p in s.problems if p.role == "connecting"]
        worst = max((_flag_pairs_error(p.scene) for p in steps), default=0.0)
        assert (worst == 0.0) if method == "world" else (worst > 0.0)
    out = tmp_path / "stretch.jsonl"
    assert main(["sequence", "--case-base", str(tmp_path / "cb.jsonl"), "--episode", e.id, "--from", str(kept[0].time),
                 "--to", str(kept[200].time), "--cut", "5", "--every", "10", "--connect", "--method", "world", "-o", str(out)]) == 0
    (seq,) = read_sequences(out)
    bridged = [p for p in seq.problems if p.role == "connecting"]
    assert bridged and all(_flag_pairs_error(p.scene) == 0.0 for p in bridged)


def test_the_limits_come_from_the_observed_games_setup(helios_cb):
    import json

    e = helios_cb.episodes[0]
    game = json.loads(e.game)
    limits = Limits.from_game(game, e.unum, 0.5)
    own = [t for u, t in game["change_player_types"] if u == e.unum and t is not None][-1]
    want = next(t for t in game["player_types"] if t["id"] == own)["player_speed_max"]
    assert limits.player_speed == want
    assert limits.other_speed == max(t["player_speed_max"] for t in game["player_types"])
    assert limits.ball_speed == game["server_params"]["ball_speed_max"]
    assert limits.turn == game["server_params"]["maxmoment"]
    assert limits.position("self") == min(0.5 * 125.1, want)
    assert Limits.from_game(None) == Limits()
    # a faster observer covers a gap in fewer steps
    a = world_of(_scene(-30.0, 0.0, 0.0))
    b = world_of(_scene(-20.0, 0.0, 0.0))
    from sequences.connecting.world import steps_needed

    assert steps_needed(a, b, Limits(alpha=0.5, player_speed=2.0)) < steps_needed(a, b, Limits(alpha=0.5))
