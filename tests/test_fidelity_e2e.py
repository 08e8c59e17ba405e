"""Fidelity end to end: stretches of the recorded ORCA game presented through the daemon over
loopback UDP to stub agents with the behaviours that make real agents sensitive to timing
(``expert_adapters/stub.py``): one that waits while the clock stands still, one that acts on
when its see arrives, one that acts on its own timer."""

from __future__ import annotations

import io
import sys

import attrs
import pytest

from expert_adapters.policies import ReactivePolicy, answers
from fakeserver.bridge.importer import import_trace
from fakeserver.commands.engine import ExpertSettings
from fakeserver.commands.engine import observed_places as _observed_places
from fakeserver.commands.engine import with_preset_options as _with_preset_options
from fakeserver.commands.run import run_loop
from sequences.cases.case import CaseBase
from sequences.cases.caselog import read_caselog
from sequences.cases.seqfile import write_sequences
from sequences.connecting.build import episode_stretch

from helpers import numbered_sequence

STUB = f"{sys.executable} -m expert_adapters.stub --host {{host}} --port {{port}} --team {{team}}"


@pytest.fixture(scope="module")
def orca(data_dir):
    episode, _ = import_trace(data_dir / "orca_l_7.jsonl.gz")
    return CaseBase((episode,))


def _run(tmp_path, seqs, stub_args: str, **kw):
    path = tmp_path / "seq.jsonl"
    write_sequences(path, seqs)
    log = tmp_path / "cases.jsonl"
    run_loop(
        ExpertSettings(f"{STUB} {stub_args}", team="Stub", timeout=120, **kw),
        [str(path)],
        str(log),
        progress=False,
        out=io.StringIO(),
        logdir=str(tmp_path / "logs"),
    )
    return read_caselog(log).cases


def test_an_agent_that_waits_while_the_clock_stands_still(tmp_path, orca):
    """The goal at 757: 50 cycles at 758. The stub answers every cycle but those whose
    sense_body repeats the time: exactly the problems where the recorded clock stood still."""
    seq = episode_stretch(orca, "orca_l_7", 745, 770, context=3)
    stopped = sum(p.clock_stopped for p in seq.problems)
    assert stopped >= 45
    cases = _run(tmp_path, [seq], "--policy reactive --wait-while-stopped", clock="synch")
    assert len(cases) == len(seq.problems)
    silent = [c.action.name == "none" for c in cases]
    assert silent == [c.problem.clock_stopped for c in cases]


def test_an_agent_that_acts_on_when_its_see_arrives(tmp_path, orca):
    """ORCA's classic sees come 40 or 90 ms into the cycle. A v7 stub that waits 65 ms for
    its see answers turn 1 on a see that came in time and turn 0 otherwise: with recorded
    timing its answers are the recording's see timing, cycle by cycle."""
    seq = episode_stretch(orca, "orca_l_7", 700, 735)
    seq = attrs.evolve(seq, header=attrs.evolve(seq.header, timing="recorded", version=7))
    offsets = [p.see_offset_ms for p in seq.problems]
    assert {round(o) for o in offsets if o is not None} >= {40, 90}
    cases = _run(
        tmp_path,
        [seq],
        "--version 7 --classic-see --policy see-age --act-on deadline:65",
        clock="realtime",
    )
    want = [1.0 if o is not None and o < 65 else 0.0 for o in offsets]
    got = [c.action.args[0] if c.action.name == "turn" else None for c in cases]
    assert got == want


def test_a_timer_driven_agent_answers_every_held_problem(tmp_path):
    """A stub that acts every 200 ms on its own clock answers some 100 ms cycles and not
    others; each problem held for 4 cycles gets its answer, the policy's for that problem:
    a command its timer sent in the first instant of a problem, before the problem's see
    had reached it (the policy's for the one before, as a real timer agent does), is not
    taken as the answer."""
    seq = numbered_sequence(8, "timer")
    policy_says = answers(ReactivePolicy("l"), [p.scene for p in seq.problems])
    cases = _run(tmp_path, [seq], "--policy reactive --act-on timer:200", clock="realtime", hold=4)
    assert [c.held for c in cases] == [4] * 8
    assert [c.action for c in cases] == policy_says


def test_observed_places_name_the_players_the_inits_will_take(tmp_path, orca):
    """Every expert stands at an observed place of the sequences: each place with
    sequences gets one first (the one with more first), then the most sequences for each
    expert standing there; none named: rcssserver's order."""
    from fakeserver.commands.expert_settings import ExpertPlace as P

    a = episode_stretch(orca, "orca_l_7", 700, 705)
    b = attrs.evolve(a, header=attrs.evolve(a.header, id="b", unum=1, goalie=True))
    path = tmp_path / "s.jsonl"
    write_sequences(path, [a, b, a])
    assert _observed_places([str(path)], 1, False) == [P("l", 7)]
    assert _observed_places([str(path)], 2, False) == [P("l", 7), P("l", 1, True)]
    assert _observed_places([str(path)], 4, False) == [P("l", 7), P("l", 1, True), P("l", 7), P("l", 7)]
    plain = attrs.evolve(a, header=attrs.evolve(a.header, unum=None))
    write_sequences(path, [plain])
    assert _observed_places([str(path)], 2, True) == [P("l", 1, True), P("l", 2)]


def test_a_presets_server_options_yield_to_the_users():
    preset = ("player::player_types=7", "player::allow_mult_default_type=true")
    assert _with_preset_options(preset, []) == list(preset)
    assert _with_preset_options(preset, ["player::player_types=18"]) == [
        "player::allow_mult_default_type=true",
        "player::player_types=18",
    ]


def test_the_trilearn_preset_runs_in_its_folder_in_its_formation_slot():
    from expert_adapters.adapter import spec_from

    spec = spec_from("trilearn", "/opt/trilearn/src")
    assert spec.cwd == "/opt/trilearn/src"  # formations.conf and player.conf are relative
    assert spec.command("127.0.0.1", 6000, "UvA_Trilearn", 7, False) == [
        "/opt/trilearn/src/trilearn_player", "-number", "7", "-host", "127.0.0.1", "-port",
        "6000", "-team", "UvA_Trilearn", "-f", "formations.conf", "-c", "player.conf",
    ]  # fmt: skip
    assert _with_preset_options(spec.server_options, []) == ["player::player_types=7"]
