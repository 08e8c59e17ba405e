"""Several experts in one daemon answer as one does: each stands at the observed place of
every sequence it is given (several at one place, each in a game of its own), and an expert
with nothing left at its place is moved (started again) to where sequences wait.

The expert is the memory stub, whose answers depend on its number (it searches and chases
by its formation slot) and on its history: an expert dealt another player's sequence, as
the daemon did before, answers as another player."""

from __future__ import annotations

import io

import attrs
import pytest

from expert_adapters.policies import answers, make_policy
from expert_adapters.simulation import observed_case_base
from fakeserver.bridge.render import wire_scene
from fakeserver.commands.engine import Engine, ExpertSettings
from sequences.cases.caselog import read_caselog
from sequences.cases.seqfile import write_sequences
from sequences.experiments.designs import connecting_trials


@pytest.fixture(scope="module")
def stub_cb():
    return observed_case_base("memory", 2, 600, 0)


def _present(tmp_path, name, sequences, players):
    path = tmp_path / f"{name}.jsonl"
    write_sequences(path, sequences)
    log = tmp_path / f"{name}.cases.jsonl"
    settings = ExpertSettings(
        "stub-memory", players=players, team="Stub", timeout=180, as_observed=True, game_logs=False
    )
    with Engine(settings, log, tmp_path / f"{name}.logs", io.StringIO()) as engine:
        presented = engine.present(path)
    return presented, read_caselog(log).cases


def _per_expert(cases):
    """The cases of each expert process, in the order it was shown them (a client's id is
    its process; records are written in order)."""
    out: dict = {}
    for c in cases:
        out.setdefault(c.client.id, []).append(c)
    return out


def _targets(cases) -> dict:
    return {c.sequence: c.action for c in cases if c.role == "target"}


def test_four_experts_answer_as_one_each_as_the_observed_player(tmp_path, stub_cb):
    trials = connecting_trials(stub_cb, 1, 30, 0, 0.05, 20, (1, 3), "last", "absolute", None, control=True)
    seqs = [t.sequence for t in trials]
    one, cases1 = _present(tmp_path, "one", seqs, 1)
    four, cases4 = _present(tmp_path, "four", seqs, 4)
    assert one.unfinished == four.unfinished == () and one.moved == four.moved == 0
    # every expert stood at the observed place of every sequence it was shown
    for cases in (cases1, cases4):
        assert {(c.client.side, c.client.unum) for c in cases} == {("l", 7)}
    # the experts shared the work (the last may connect after the others took it all),
    # each at a seat of its own at the one place
    experts = {c.client.id for c in cases4}
    assert len(experts) >= 2
    assert {c.client.seat for c in cases4} == set(range(1, len(experts) + 1))
    # each one's answers are its policy's on what it was shown, in order
    for cases in (cases1, cases4):
        for shown in _per_expert(cases).values():
            want = answers(make_policy("memory", "l", 7), [wire_scene(c.problem.scene, 19) for c in shown])
            assert [c.action for c in shown] == want
    # and the scored answers (after a window of 17 or more cycles) are the same, action
    # and arguments, with four experts as with one
    t1, t4 = _targets(cases1), _targets(cases4)
    assert t1.keys() == t4.keys() == {s.header.id for s in seqs}
    assert t1 == t4


def test_an_expert_with_nothing_left_at_its_place_is_moved_where_sequences_wait(tmp_path, stub_cb):
    """Sequences of two observed players (7 and 9, three times as many for 7): one expert
    serves the place with more first, then is started again at the other; two experts
    start one at each (the one at 9, done first, may be moved to help at 7 where more than
    one sequence still waits)."""
    trials = connecting_trials(stub_cb, 1, 12, 0, 0.05, 20, (1, 3), "last", "absolute", None, control=False)
    seqs = [t.sequence for t in trials]
    as_nine = [
        attrs.evolve(s, header=attrs.evolve(s.header, id=s.header.id + "-9", unum=9)) for s in seqs[:8]
    ]
    every = seqs + as_nine
    one, cases1 = _present(tmp_path, "one", every, 1)
    two, cases2 = _present(tmp_path, "two", every, 2)
    assert one.unfinished == two.unfinished == ()
    assert one.moved == 1 and two.moved <= 1
    place = {s.header.id: (s.header.side, s.header.unum) for s in every}
    for cases in (cases1, cases2):
        assert all((c.client.side, c.client.unum) == place[c.sequence] for c in cases)
        assert {c.sequence for c in cases} == set(place)
        for shown in _per_expert(cases).values():
            unum = shown[0].client.unum
            want = answers(make_policy("memory", "l", unum), [wire_scene(c.problem.scene, 19) for c in shown])
            assert [c.action for c in shown] == want
    # one expert: all of 7's first (24 sequences against 8), then, moved, 9's
    firsts = [(c.client.unum) for c in cases1]
    assert firsts == sorted(firsts)
    # two: one at each place from the start
    first_of = {}
    for c in cases2:
        first_of.setdefault(c.client.id, c.client.unum)
    assert [first_of[k] for k in sorted(first_of)][:2] == [7, 9]


def test_experts_over_two_daemons_answer_as_one_each_in_its_share(tmp_path, stub_cb):
    """Four experts over two daemons (two each, their own case logs): every sequence
    presented once, by an expert at its observed place, its answers the policy's; the shares
    as even as the sequences allow."""
    from fakeserver.commands.daemons import Engines, case_logs_of

    trials = connecting_trials(stub_cb, 1, 20, 0, 0.05, 20, (1, 3), "last", "absolute", None, control=True)
    seqs = [t.sequence for t in trials]
    path = tmp_path / "s.jsonl"
    write_sequences(path, seqs)
    log = tmp_path / "cases.jsonl"
    settings = ExpertSettings(
        "stub-memory", players=4, team="Stub", timeout=180, as_observed=True, game_logs=False, daemons=2
    )
    with Engines(settings, log, tmp_path / "logs", io.StringIO()) as engines:
        assert len(engines.engines) == 2
        presented = engines.present(path)
    logs = case_logs_of(log)
    assert logs == [log, tmp_path / "cases.d2.jsonl"]
    by_log = [read_caselog(p).cases for p in logs]
    cases = [c for cs in by_log for c in cs]
    assert presented.unfinished == () and presented.sequences == len(seqs)
    assert {c.sequence for c in cases} == {s.header.id for s in seqs}
    assert all(cs for cs in by_log)  # both daemons presented
    sizes = [sum(1 for c in cs) for cs in by_log]
    assert abs(sizes[0] - sizes[1]) <= 60  # about half each (a sequence is at most 22)
    assert {(c.client.side, c.client.unum) for c in cases} == {("l", 7)}
    for cs in by_log:
        for shown in _per_expert(cs).values():
            want = answers(make_policy("memory", "l", 7), [wire_scene(c.problem.scene, 19) for c in shown])
            assert [c.action for c in shown] == want
