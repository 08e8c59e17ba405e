"""The paper's sections 6.2 and 6.3 at small scale, end to end: stub agents as subprocesses,
the daemon, sequences of an observed episode presented in its original order, with gaps
bridged by connecting problems, with the gaps left open, and shuffled.

For the memory stub (its answers depend on what it saw before) the orders matter as the
paper found: F(original) > F(with connecting problems) > F(without) > F(random order). For
the reactive stub they make no difference."""

from __future__ import annotations

import io
import math

import attrs
import numpy as np
import pytest

from expert_adapters.policies import answers, make_policy
from fakeserver.commands.demo import wire_scene
from fakeserver.commands.engine import ExpertSettings
from fakeserver.commands.run import run_loop
from sequences.cases.caselog import read_caselog
from sequences.cases.problem import Problem, Sequence, SequenceHeader
from sequences.cases.scene import BodySense, Scene, SeenObject
from sequences.cases.seqfile import write_sequences
from sequences.connecting.connectors import connectors
from sequences.experiments.evaluation import evaluate


def _episode(n: int = 240) -> list[Scene]:
    """A ball that swings in and out of view (the cone is +-30 deg in synch-see narrow) and
    comes and goes between 1.5 m and 14.5 m."""
    out = []
    for t in range(n):
        d = 8.0 + 6.5 * math.sin(2 * math.pi * t / 37)
        a = 40 * math.sin(2 * math.pi * t / 23)
        objs = [SeenObject("flag", ("c",), dist=20.0, dir=-5.0)]
        if abs(a) < 30:
            objs.append(
                SeenObject("ball", dist=round(d, 1), dir=float(round(a)), dist_chg=0.0, dir_chg=0.0)
            )
        out.append(Scene(tuple(objs), BodySense(view_width="narrow", capacity=130600.0)))
    return out


def _sequences(policy: str) -> dict[str, Sequence]:
    scenes = _episode()
    # the expert observed in order: its answers are the known ones
    # (as player 1: the stub connects alone; the memory policy searches by its number)
    known = answers(make_policy(policy, "l", 1), [wire_scene(s, 19) for s in scenes])
    problems = [
        Problem(s, 1000 + t, "play_on", "target", None, a)
        for t, (s, a) in enumerate(zip(scenes, known, strict=True))
    ]
    kept = [i for i in range(len(problems)) if i % 10 < 5]  # 5 of every 10 cycles cut out
    bridged = []
    for j, i in enumerate(kept):
        if j and kept[j - 1] + 1 != i:
            c = connectors(problems[kept[j - 1]], problems[i], 0.02, half_angle=30.0)
            bridged += [attrs.evolve(p, answer=None) for p in c.problems(role="connecting")[:-1]]
        bridged.append(problems[i])
    order = np.random.default_rng(0).permutation(len(problems))
    return {
        "original": Sequence(SequenceHeader("original"), tuple(problems)),
        "connect": Sequence(SequenceHeader("connect", alpha=0.02), tuple(bridged)),
        "without": Sequence(SequenceHeader("without"), tuple(problems[i] for i in kept)),
        "random": Sequence(SequenceHeader("random"), tuple(problems[i] for i in order)),
    }


def _f(policy: str, tmp_path) -> dict[str, float]:
    out = {}
    for name, seq in _sequences(policy).items():
        path = tmp_path / f"{policy}-{name}.jsonl"
        write_sequences(path, [seq])
        log = tmp_path / f"{policy}-{name}.cases.jsonl"
        stub = f"{__import__('sys').executable} -m expert_adapters.stub --host {{host}} --port {{port}} --team {{team}} --policy {policy}"
        run_loop(
            ExpertSettings(stub, team="Stub", timeout=90),
            [str(path)],
            str(log),
            progress=False,
            out=io.StringIO(),
        )
        cases = read_caselog(log).cases
        pairs = [(c.answer.name, c.action.name) for c in cases if c.role == "target"]
        assert len(pairs) == sum(p.role == "target" for p in seq.problems)
        out[name] = evaluate(pairs).global_f
    return out


@pytest.mark.slow
def test_orders_matter_for_a_memory_agent(tmp_path):
    f = _f("memory", tmp_path)
    print("memory stub: " + ", ".join(f"F({k}) = {v:.3f}" for k, v in f.items()))
    assert f["original"] == 1.0
    assert f["original"] > f["connect"] > f["without"] > f["random"]


@pytest.mark.slow
def test_orders_do_not_matter_for_a_reactive_agent(tmp_path):
    f = _f("reactive", tmp_path)
    print("reactive stub: " + ", ".join(f"F({k}) = {v:.3f}" for k, v in f.items()))
    assert set(f.values()) == {1.0}
