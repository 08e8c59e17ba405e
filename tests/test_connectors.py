"""Connectors (the paper's Algorithm 1): its properties with hypothesis, the vectorised
implementation against the plain reference, and what the wire shows of it."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_connectors import reference_connectors

from fakeserver.protocol import format_see, parse_see
from fakeserver.render import see_event
from sequences.connectors import ANGULAR, ATTRS, QUANTA, connectors, step_bounds
from sequences.problem import Problem
from sequences.scene import BodySense, Scene, SeenObject, object_type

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
    for _ in range(draw(st.integers(0, 2))):
        objs.append(
            SeenObject(
                "player",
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


@given(scene(), scene(), alphas)
@settings(max_examples=150, deadline=None)
def test_vectorised_equals_the_plain_reference(s1, s2, alpha):
    s2 = Scene(s2.objects, s1.body)  # the reference walks stimuli only
    ps, pe = Problem(s1, 1), Problem(s2, 2)
    c = connectors(ps, pe, alpha, team="A")
    ref = reference_connectors(ps, pe, alpha, team="A")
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
