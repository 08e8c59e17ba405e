"""The imitation agent (sequences.active.imitation, expert_adapters.imitator, ``fakeserver imitate``):
its decision is the search's nearest case, adapted by the documented rule; offline scores and
coverage; runtime identification over loopback against the daemon fed a recorded stretch."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sequences.active.imitation import (
    Imitator,
    adapt_action,
    coverage_sweep,
    labelled_cases,
    offline_evaluation,
    split_by_time,
)
from sequences.cases.case import CaseBase, Episode
from sequences.cases.problem import Action
from sequences.cases.scene import BodySense, Scene, SeenObject
from sequences.store.search import CaseIndex

from paths import DATA, ROOT

TRACE = DATA / "helios_base_l_7.jsonl.gz"


@pytest.fixture(scope="module")
def helios_cb():
    from fakeserver.bridge.importer import import_any

    cb, _reports = import_any([str(TRACE)])
    return cb


def _scene(*objects, head=0.0):
    return Scene(tuple(objects), BodySense(head_angle=head))


def _ball(d, a):
    return SeenObject("ball", dist=d, dir=a)


def _flag(a, *marker):
    return SeenObject("flag", marker, dist=30.0, dir=a)


@given(
    ball_then=st.floats(-50, 50),
    ball_now=st.floats(-170, 170),
    offset=st.floats(-10, 10),
    head_then=st.floats(-90, 90),
    head_now=st.floats(-90, 90),
)
@settings(max_examples=200, deadline=None)
def test_a_turn_keeps_its_offset_from_the_object_it_turned_to(ball_then, ball_now, offset, head_then, head_now):
    """The case turned to the ball (within the tolerance); now the ball is elsewhere: the turn
    goes where the ball is now, with the same offset (body-relative: see dir + head angle)."""
    then = _scene(_ball(5.0, ball_then - head_then), _flag(ball_then - head_then + 40, "c"), head=head_then)
    now = _scene(_ball(5.0, ball_now - head_now), head=head_now)
    action, ref = adapt_action(Action("turn", (ball_then + offset,)), then, now)
    assert ref == "ball"
    want = ((ball_now + offset + 180) % 360) - 180
    got = action.args[0]
    assert min(abs(got - want), 360 - abs(got - want)) < 0.02


def test_a_kick_aims_at_the_same_goal_and_unknown_references_reuse_the_case():
    goal = SeenObject("goal", ("r",), dist=20.0, dir=30.0)
    then = _scene(_ball(0.5, -60.0), goal)
    now = _scene(_ball(0.5, -60.0), SeenObject("goal", ("r",), dist=22.0, dir=-12.0))
    kicked, ref = adapt_action(Action("kick", (80.0, 28.0)), then, now)
    assert ref == "goal r" and kicked.args == (80.0, -14.0)  # power kept, direction -12 - 2
    # the goal is not seen now: the case's kick as it is
    as_is, ref = adapt_action(Action("kick", (80.0, 28.0)), then, _scene(_ball(0.5, -60.0)))
    assert ref is None and as_is.args == (80.0, 28.0)
    # nothing within the tolerance in the case's scene: as it is
    lone, ref = adapt_action(Action("turn", (100.0,)), then, now)
    assert ref is None and lone.args == (100.0,)
    # a dash without a direction, a move: reused
    assert adapt_action(Action("dash", (70.0,)), then, now) == (Action("dash", (70.0,)), None)
    assert adapt_action(Action("move", (-10.0, 3.0)), then, now)[0] == Action("move", (-10.0, 3.0))


def test_the_decision_is_the_nearest_case_and_votes_with_k(helios_cb):
    index = CaseIndex(helios_cb)
    plain = Imitator(index, threshold=0.9, k=1, adapt="none")
    rng = np.random.default_rng(3)
    cases = helios_cb.episodes[0].cases
    for i in rng.choice(len(cases), 40, replace=False):
        scene = cases[int(i)].scene
        best = index.brute_force(scene, helios_cb.episodes[0].team, k=1)[0]
        d = plain.decide(scene, helios_cb.episodes[0].team)
        assert d.similarity == pytest.approx(best.similarity)
        assert d.action == Action(best.case.action.name, best.case.action.args)
        assert d.covered == (best.similarity >= 0.9)
    # k = 3: the action name with the largest summed similarity among the three
    voter = Imitator(index, k=3, adapt="none")
    scene = cases[500].scene
    found = index.nearest(scene, helios_cb.episodes[0].team, k=3)
    votes = {}
    for m in found:
        votes[m.case.action.name] = votes.get(m.case.action.name, 0.0) + m.similarity
    assert voter.decide(scene, helios_cb.episodes[0].team).action.name == max(votes, key=votes.get)


def test_offline_scores_coverage_and_the_split(helios_cb):
    train, test = split_by_time(helios_cb, 0.5)
    assert len(train) + len(test) == len(helios_cb)
    assert max(c.time for c in train.episodes[0].cases) <= min(c.time for c in test.episodes[0].cases)
    small = CaseBase((Episode("e", test.episodes[0].cases[:300], train.episodes[0].team),))
    imitator = Imitator(CaseIndex(train), threshold=0.8)
    report = offline_evaluation(imitator, labelled_cases(small))
    assert report.cases == 300 and report.evaluation.cases == 300
    covers = [c for _t, c in report.sweep]
    assert all(a >= b for a, b in zip(covers, covers[1:], strict=False))  # never rises with T
    assert report.coverage == pytest.approx(float(np.mean(report.similarities >= 0.8)))
    assert 0.0 < report.evaluation.global_f <= 1.0
    # tested on the cases it holds, every stimulus is covered
    itself = offline_evaluation(Imitator(CaseIndex(small), threshold=0.95), labelled_cases(small))
    assert itself.coverage == 1.0
    assert coverage_sweep(np.array([0.5, 0.7, 0.9]), (0.6, 0.8)) == ((0.6, 2 / 3), (0.8, 1 / 3))


def test_cli_offline_table_json_and_plot(tmp_path, helios_cb):
    from sequences.cases.case import write_casebase

    cb = tmp_path / "cb.jsonl"
    e = helios_cb.episodes[0]
    write_casebase(cb, CaseBase((Episode(e.id, e.cases[:1200], e.team, e.side, e.unum, e.version),)))
    r = subprocess.run(
        [sys.executable, "-m", "fakeserver", "imitate", "--offline", "--case-base", str(cb), "--split", "0.75",
         "--threshold", "0.85", "--json", str(tmp_path / "r.json"), "--plot", str(tmp_path / "c.png")],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "global F" in r.stdout and "coverage at T 0.85" in r.stdout
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["cases"] == 300 and rep["threshold"] == 0.85
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run(
        [sys.executable, "-m", "fakeserver", "imitate", "--offline", "--case-base", str(cb)],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert bad.returncode == 2 and "--test" in bad.stderr


def test_runtime_identification_against_the_daemon_fed_a_recorded_stretch(tmp_path, helios_cb):
    """The imitator plays a recorded stretch through the daemon; the stimuli it logs as
    uncovered are exactly the presented ones whose best similarity (offline search over the
    same case base) is below T."""
    from fakeserver.commands.demo import wire_scene
    from sequences.active.mining import read_problems
    from sequences.cases.case import write_casebase
    from sequences.cases.caselog import read_caselog
    from sequences.cases.problem import Sequence, SequenceHeader
    from sequences.cases.seqfile import write_sequences
    from sequences.connecting.build import case_problems

    e = helios_cb.episodes[0]
    learn = CaseBase((Episode(e.id, e.cases[:600], e.team, e.side, e.unum, e.version),))
    cb = tmp_path / "cb.jsonl"
    write_casebase(cb, learn)
    # the recorded cycles that have a see: the imitator asks for a see every cycle (narrow,
    # synch-see), so each one reaches it in its own cycle
    seen = [c for c in e.cases[900:1060] if c.scene.objects is not None]
    seq = Sequence(SequenceHeader("stretch"), tuple(case_problems(seen)))
    write_sequences(tmp_path / "seq.jsonl", [seq])
    threshold = 0.9
    expert = (
        f"{sys.executable} -m fakeserver imitate --case-base {cb} --host {{host}} --port {{port}} "
        f"--team {{team}} --threshold {threshold} --log-uncovered {tmp_path / 'uncovered.jsonl'} "
        f"--summary {tmp_path / 'summary.json'} --max-seconds 120 --view narrow"
    )
    r = subprocess.run(
        [sys.executable, "-m", "fakeserver", "run", "--expert", expert, "--team", e.team or "HELIOS_base",
         "--sequences", str(tmp_path / "seq.jsonl"), "-o", str(tmp_path / "cases.jsonl"), "--clock", "synch"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr + r.stdout
    logged = read_caselog(tmp_path / "cases.jsonl").cases
    assert len(logged) == len(seq)
    index = CaseIndex(learn)
    shown = [wire_scene(rec.problem.scene, 19) for rec in logged]
    below = sorted(s for s in (index.brute_force(x, e.team, k=1)[0].similarity for x in shown) if s < threshold)
    assert below, "the stretch should hold stimuli the first 600 cases do not cover"
    got = read_problems(tmp_path / "uncovered.jsonl")
    objects = {x.objects for x in shown}
    during = [(rec["best_similarity"], p) for _id, p, rec in got if p.scene.objects in objects]
    # every stimulus of the stretch that was below T, and only those, with the same similarity
    assert [x for x, _p in sorted(during, key=lambda x: x[0])] == pytest.approx(below, abs=1e-9)
    # the rest: the daemon's idle cycles before the stretch (its settling cycle and the five
    # of its lead-in before kick-off: the stretch opens mid-game) and after it
    assert len(got) - len(during) <= 10
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["uncovered"] == len(got) and summary["decisions"] >= len(seq)
    # the problems file is what `fakeserver connect` takes
    c = subprocess.run(
        [sys.executable, "-m", "fakeserver", "connect", "--case-base", str(cb), "--problems",
         str(tmp_path / "uncovered.jsonl"), "-o", str(tmp_path / "conn.jsonl")],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert c.returncode == 0, c.stderr
    assert f"{len(got)} sequences" in c.stdout
