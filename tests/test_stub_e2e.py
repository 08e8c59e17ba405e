"""End to end with real processes over loopback: the daemon and a stub agent as
subprocesses, the built-in sequences fed, answered and evaluated. Through the wire the
answers equal the policy's own offline answers (F = 1.0): any difference is a daemon fault."""

from __future__ import annotations

import io

import pytest

from expert_adapters.policies import MemoryPolicy, ReactivePolicy, answers
from fakeserver.demo import demo_sequences, run_demo, wire_scene
from sequences.scene import Scene, SeenObject


@pytest.mark.parametrize("policy", ["memory", "reactive"])
def test_demo_answers_equal_the_offline_policy(policy, tmp_path):
    out = io.StringIO()
    result = run_demo(policy, 19, out=out, workdir=tmp_path, timeout=60)
    assert result["global_f"] == 1.0, out.getvalue()
    assert result["exact"] == result["cases"] == sum(len(s) for s in demo_sequences())


def test_demo_for_an_old_protocol_version(tmp_path):
    out = io.StringIO()
    result = run_demo("reactive", 9, out=out, workdir=tmp_path, timeout=60)
    assert result["global_f"] == 1.0, out.getvalue()


def test_memory_policy_depends_on_history_and_reactive_does_not():
    ball = Scene((SeenObject("ball", dist=5.0, dir=40.0),))
    empty = Scene(())
    # the same empty see after a ball at 40 deg, or after nothing
    after_ball = answers(MemoryPolicy(), [ball, empty])[-1]
    cold = answers(MemoryPolicy(), [empty])[-1]
    assert after_ball != cold
    assert answers(ReactivePolicy(), [ball, empty])[-1] == answers(ReactivePolicy(), [empty])[-1]


def test_wire_scene_rounds_as_the_codec():
    s = Scene((SeenObject("ball", dist=5.04, dir=12.6),))
    w = wire_scene(s, 19)
    assert w.objects[0].dist == 5.04 and w.objects[0].dir == 13.0
