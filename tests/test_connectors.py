"""Connectors (the paper's Algorithm 1): its properties with hypothesis, the vectorised
implementation against the plain reference, and what the wire shows of it."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_connectors import (  # the tests' own tables
    ANGULAR,
    ATTRS,
    QUANTA,
    reference_connectors,
    step_bounds,
)

from fakeserver.bridge.render import see_event
from fakeserver.protocol import format_see, parse_see
from sequences.cases.problem import Problem
from sequences.cases.scene import BodySense, Scene, SeenObject, object_type
from sequences.connecting.connectors import SceneTable, connect_many, connectors

FLAGS = [
    ("c",),
    ("r", "t"),
    ("l", "t"),
    ("p", "r", "c"),
    ("t", "r", "10"),
    ("b", "l", "20"),
    ("g", "r", "b"),
]


@st.composite
def scene(draw, half=45.0):
    objs = []
    for marker in draw(st.lists(st.sampled_from(FLAGS), unique=True, max_size=6)):
        objs.append(
            SeenObject(
                "flag",
                marker,
                dist=draw(st.floats(1, 100)).__round__(1),
                dir=float(draw(st.integers(-44, 44))),
            )
        )
    if draw(st.booleans()):
        objs.append(
            SeenObject(
                "ball",
                dist=round(draw(st.floats(0.3, 60)), 1),
                dir=float(draw(st.integers(-44, 44))),
                dist_chg=round(draw(st.floats(-2, 2)), 2),
                dir_chg=round(draw(st.floats(-20, 20)), 1),
            )
        )
    for unum in draw(st.lists(st.integers(1, 11), unique=True, max_size=3)):
        objs.append(
            SeenObject(
                "player",
                (),
                draw(st.sampled_from(["A", "B"])),
                unum,
                dist=round(draw(st.floats(1, 40)), 1),
                dir=float(draw(st.integers(-44, 44))),
                dist_chg=0.0,
                dir_chg=0.0,
                body=float(draw(st.integers(-180, 180))),
                head=float(draw(st.integers(-180, 180))),
            )
        )
    for team in draw(st.lists(st.sampled_from([None, None, "A", "B"]), max_size=3)):
        # far players: the team at most, no number (no identity)
        objs.append(
            SeenObject(
                "player",
                (),
                team,
                dist=round(draw(st.floats(20, 80)), 1),
                dir=float(draw(st.integers(-44, 44))),
            )
        )
    if draw(st.booleans()):
        objs.append(
            SeenObject(
                "flag",
                close=True,
                dist=round(draw(st.floats(0.5, 3)), 1),
                dir=float(draw(st.integers(-180, 180))),
            )
        )
    return Scene(tuple(objs), BodySense(stamina=float(draw(st.integers(2000, 8000)))))


alphas = st.sampled_from([0.02, 0.05, 0.1, 0.25, 1.0])


def _counts(objs, team="A"):
    return Counter(object_type(o, team) for o in objs)


@given(scene(), scene(), alphas)
@settings(max_examples=150, deadline=None)
def test_connector_properties(s1, s2, alpha):
    ps, pe = Problem(s1, 1), Problem(s2, 2, role="target")
    c = connectors(ps, pe, alpha, team="A")
    if s1 == s2:
        assert len(c) == 0 and c.problems() == []
        return
    probs = c.problems()
    assert probs[-1] == pe  # the sequence ends with Pe
    assert len(c) <= 2 * math.ceil(1 / alpha) + 3  # the length bound alpha implies
    bounds = step_bounds(alpha)
    # every attribute of every stimulus moves by at most its bound between consecutive steps
    prev_vals = np.array(
        [[math.nan if getattr(o, a) is None else getattr(o, a) for a in ATTRS] for o in c.objects]
    ).reshape(len(c.objects), len(ATTRS))
    start_vals = {id(o): o for o in s1.objects}
    del start_vals
    vals = c.values
    for k in range(1, len(c)):
        both = c.present[k] & c.present[k - 1]
        d = vals[k, both] - vals[k - 1, both]
        d = np.where(ANGULAR, (d + 180) % 360 - 180, d)
        assert np.all(np.nan_to_num(np.abs(d)) <= bounds + 1e-9)
    del prev_vals
    # the count of each type stays between the start and end counts
    lo_hi = {}
    a, b = _counts(s1.objects), _counts(s2.objects)
    for t in set(a) | set(b):
        lo_hi[t] = (min(a[t], b[t]), max(a[t], b[t]))
    for p in probs:
        n = _counts(p.scene.objects)
        for t, (lo, hi) in lo_hi.items():
            assert lo <= n[t] <= hi, (t, n[t], lo, hi)
    # identical inputs give identical output
    again = connectors(ps, pe, alpha, team="A")
    assert np.array_equal(np.nan_to_num(again.values, nan=-999), np.nan_to_num(c.values, nan=-999))
    assert np.array_equal(again.present, c.present)


def _same_as_reference(c, ref):
    assert len(ref) == len(c)
    for k, step in enumerate(ref):
        mine = sorted(
            (c.objects[m].name, tuple(np.round(np.nan_to_num(c.values[k, m], nan=-999), 6)))
            for m in np.flatnonzero(c.present[k])
        )
        theirs = sorted(
            (o.name, tuple(np.round(np.nan_to_num(np.array(v), nan=-999), 6))) for o, v in step
        )
        assert mine == theirs, k


@given(scene(), scene(), alphas)
@settings(max_examples=150, deadline=None)
def test_vectorised_equals_the_plain_reference(s1, s2, alpha):
    s2 = Scene(s2.objects, s1.body)  # the reference walks stimuli only
    ps, pe = Problem(s1, 1), Problem(s2, 2)
    _same_as_reference(
        connectors(ps, pe, alpha, team="A"), reference_connectors(ps, pe, alpha, team="A")
    )


@given(
    st.lists(scene(), min_size=2, max_size=8),
    st.lists(st.tuples(st.integers(0, 7), st.integers(0, 7)), min_size=1, max_size=12),
    st.lists(st.sampled_from(["A", "B", None]), min_size=12, max_size=12),
    alphas,
)
@settings(max_examples=60, deadline=None)
def test_one_batch_equals_the_reference_pair_by_pair(scenes, pairs, teams, alpha):
    """connect_many over pairs of one table (repeats, reversed pairs, equal problems, and
    a different observer team per pair) gives each pair what the reference gives it."""
    body = scenes[0].body  # the reference walks stimuli only
    problems = [Problem(Scene(s.objects, body), n) for n, s in enumerate(scenes)]
    pairs = [(i % len(scenes), j % len(scenes)) for i, j in pairs]
    teams = teams[: len(pairs)]
    table = SceneTable.of(problems)
    got = connect_many(table, pairs, alpha, team=teams)
    assert len(got) == len(pairs)
    for c, (i, j), team in zip(got, pairs, teams, strict=True):
        assert c.start is problems[i] and c.end is problems[j]
        _same_as_reference(c, reference_connectors(problems[i], problems[j], alpha, team=team))


def test_a_repeated_identity_pairs_in_order():
    """Where a scene names one object twice (not from a real server, but a file may), the
    k-th of it in the start pairs with the k-th in the end, as the reference does."""
    f = lambda d: SeenObject("flag", ("c",), dist=d, dir=0.0)  # noqa: E731
    ps = Problem(Scene((f(10.0), f(20.0), f(30.0))))
    pe = Problem(Scene((f(12.0), f(22.0))))
    c = connectors(ps, pe, 0.05)
    _same_as_reference(c, reference_connectors(ps, pe, 0.05))
    first = c.problems()[0].scene.objects
    # 10 -> 12 and 20 -> 22 (within a step); the third leaves, turning away 18 deg a step
    assert sorted((o.dist, o.dir) for o in first) == [(12.0, 0.0), (22.0, 0.0), (30.0, 18.0)]


def test_problems_rebuild_seen_objects_field_by_field():
    """Connection.problems builds SeenObjects positionally: the fields after the identity
    must be ATTRS in order, then the action."""
    import attrs

    names = [f.name for f in attrs.fields(SeenObject)]
    assert names[6:13] == list(ATTRS) and names[13:] == ["action"]


def test_relative_mode_arrives_together():
    a = Scene(
        (SeenObject("ball", dist=10.0, dir=0.0), SeenObject("flag", ("c",), dist=50.0, dir=30.0)),
        BodySense(),
    )
    b = Scene(
        (SeenObject("ball", dist=2.0, dir=20.0), SeenObject("flag", ("c",), dist=40.0, dir=10.0)),
        BodySense(),
    )
    c = connectors(Problem(a), Problem(b), 0.1, mode="relative")
    assert len(c) == 10
    ball = [next(o.dist for o in p.scene.objects if o.kind == "ball") for p in c.problems()]
    assert ball == pytest.approx([10 - 0.8 * k for k in range(1, 11)])


def test_leavers_go_out_across_the_nearest_edge_and_entrants_come_in():
    a = Scene((SeenObject("flag", ("r", "t"), dist=30.0, dir=30.0),), BodySense())
    b = Scene((SeenObject("flag", ("l", "t"), dist=20.0, dir=-10.0),), BodySense())
    c = connectors(Problem(a), Problem(b), 0.05)  # 18 deg a step, cone +-45
    seen = [[(o.name, o.dir) for o in p.scene.objects] for p in c.problems()]
    # step 1: r t reaches 46 deg, one beyond the edge, and is gone; l t appears at the edge
    # nearest to it (-45) as r t goes, then moves in 18 deg a step to -10
    assert seen == [[("flag l t", -45.0)], [("flag l t", -27.0)], [("flag l t", -10.0)]]


def test_what_the_wire_shows_changes_gradually():
    """After the codec's quantisation (directions to whole degrees, distances as sent), each
    stimulus the expert sees changes by at most the step bound (plus one quantum at the end)."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        objs_a = tuple(
            SeenObject(
                "flag", m, dist=round(float(rng.uniform(5, 90)), 2), dir=float(rng.uniform(-40, 40))
            )
            for m in FLAGS[: rng.integers(2, 6)]
        )
        objs_b = tuple(
            SeenObject(
                "flag", m, dist=round(float(rng.uniform(5, 90)), 2), dir=float(rng.uniform(-40, 40))
            )
            for m in FLAGS[rng.integers(0, 3) : 6]
        )
        alpha = float(rng.choice([0.02, 0.05, 0.1]))
        c = connectors(
            Problem(Scene(objs_a, BodySense())), Problem(Scene(objs_b, BodySense())), alpha
        )
        bound = step_bounds(alpha)
        shown = []
        for p in c.problems():
            see = parse_see(format_see(see_event(0, p.scene.objects, 19), 19))
            shown.append({o.name.marker: (o.dist, o.dir) for o in see.objects})
        for prev, cur in zip(shown, shown[1:], strict=False):
            for marker in set(prev) & set(cur):
                assert abs(cur[marker][0] - prev[marker][0]) <= bound[0] + QUANTA[0] + 1e-9
                assert abs(cur[marker][1] - prev[marker][1]) <= bound[1] + QUANTA[1] + 1e-9


def test_equal_problems_give_nothing():
    s = Scene((SeenObject("ball", dist=1.0, dir=0.0),), BodySense())
    assert len(connectors(Problem(s), Problem(s), 0.05)) == 0
    with pytest.raises(ValueError, match="alpha"):
        connectors(Problem(s), Problem(s), 0.0)
