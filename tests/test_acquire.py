"""The active loop end to end (``fakeserver acquire``, sequences.active.acquire): one round with the
memory stub as the expert on the shared helios-base game, its campaign folder, report and
resume."""

from __future__ import annotations

import json
import subprocess
import sys

import attrs
import pytest

from sequences.cases.case import CaseBase, Episode
from sequences.store.search import CaseIndex

from paths import DATA, ROOT

TRACE = DATA / "helios_base_l_7.jsonl.gz"


@pytest.fixture(scope="module")
def helios_cb():
    from fakeserver.bridge.importer import import_any

    cb, _reports = import_any([str(TRACE)])
    return cb


def test_a_round_of_acquire_with_the_memory_stub_raises_coverage_and_adds_rare_actions(tmp_path, helios_cb):
    """The loop end to end in CI: the shared helios-base trace cut in three by time (learn,
    secondary to mine, held-out test), the memory stub as the expert, one round."""
    from sequences.cases.case import read_casebase, write_casebase

    e = helios_cb.episodes[0]
    n = len(e.cases)

    def part(a, b, name):
        path = tmp_path / f"{name}.jsonl"
        eid = f"{e.id}-{name}"
        cases = tuple(attrs.evolve(c, episode=eid, index=i) for i, c in enumerate(e.cases[int(a * n) : int(b * n)]))
        write_casebase(path, CaseBase((Episode(eid, cases, e.team, e.side, e.unum, e.version),)))
        return str(path)

    first, secondary, test = part(0.0, 0.2, "first"), part(0.2, 0.5, "secondary"), part(0.8, 0.9, "test")
    # runtime problems, as `fakeserver imitate --log-uncovered` writes them: 20 stimuli of the
    # game's 60-70% that the first case base does not cover
    from sequences.active.mining import ProblemOfInterest, ProblemsWriter
    from sequences.cases.problem import Problem

    index = CaseIndex(read_casebase(first))
    runtime = tmp_path / "runtime.jsonl"
    with ProblemsWriter(runtime, {"source": "runtime", "team": e.team}) as out:
        k = 0
        for c in e.cases[int(0.6 * n) :]:
            sim = index.best_similarity(c.scene, e.team)
            if c.scene.objects is not None and sim < 0.85:
                out.write(ProblemOfInterest(f"runtime:{e.team}_l_7", k, c.time, ("uncovered",), sim, None, "dash", 0.5, e.team),
                          Problem(c.scene, c.time, c.play_mode))  # fmt: skip
                k += 1
                if k == 20:
                    break
    camp = tmp_path / "camp"
    cmd = [sys.executable, "-m", "fakeserver", "acquire", "--case-base", first, "--expert", "stub-memory",
           "--secondary", secondary, "--problems", str(runtime), "--test", test, "--threshold", "0.85",
           "--rare-below", "0.05", "--max-problems", "600", "--rounds", "1", "-o", str(camp)]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr + r.stdout
    rows = json.loads((camp / "rounds.json").read_text())
    before, after = rows
    # every problem mining found and the runtime ones, one case each
    assert after["targets"] == 600 and after["added"] == 600
    put = [json.loads(x) for x in (camp / "round-1" / "problems.jsonl").read_text().splitlines()[1:]]
    assert sum(p["episode"].startswith("runtime:") for p in put) == 20
    assert after["coverage"] > before["coverage"]
    assert after["rare_targets"] > 0
    rare = after["rare_answered"]
    assert sum(v["asked"] for v in rare.values()) == after["rare_targets"]
    assert rare["kick"]["answered_so"] > 0  # the stub kicked where mining said kicks are rare
    added = read_casebase(camp / "round-1" / "added.jsonl")
    assert added.episodes[0].id == "active-r1" and "round 1" in added.episodes[0].source
    # each case says which round, which sequence and which expert it came from
    first_case = added.episodes[0].cases[0]
    assert first_case.source.startswith("active: round 1, connect:r1-p") and "stub-memory" in first_case.source
    assert added.action_counts()["kick"] >= rare["kick"]["answered_so"]
    from sequences.store.arrow import open_store, part_files
    from sequences.store.opening import load_casebase

    assert len(part_files(camp / "casebase.arrow")) == 1  # the round's answers, appended
    assert len(open_store(camp / "casebase.arrow", parts=0)) == len(read_casebase(first))
    assert len(load_casebase(camp / "casebase.arrow")) == len(read_casebase(first)) + 600
    report = (camp / "report.md").read_text()
    assert "| 1 | " in report and "kick: " in report and (camp / "rounds.png").exists()
    # resumable: the round done is kept, not presented again
    again = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    assert "round 1: done before, kept" in again.stdout
    assert json.loads((camp / "rounds.json").read_text()) == rows
    refused = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert refused.returncode == 2 and "--resume" in refused.stderr


def test_a_round_puts_the_rare_problems_first_then_the_least_covered():
    from sequences.active.acquire import select_targets
    from sequences.active.mining import ProblemOfInterest
    from sequences.cases.problem import Problem
    from sequences.cases.scene import Scene

    def poi(i, reasons, sim):
        return ProblemOfInterest("sec", i, i, reasons, sim, None, "kick" if "rare" in reasons else "dash", 0.01, "T")

    mined = [(poi(i, r, s), Problem(Scene(None), i), "T") for i, (r, s) in enumerate(
        [(("uncovered",), 0.5), (("rare",), 0.9), (("uncovered", "rare"), 0.2), (("uncovered",), 0.1)])]  # fmt: skip
    runtime = [("poi-0", Problem(Scene(None), 99), {"reasons": ["uncovered"], "best_similarity": 0.3, "team": "T"})]
    got = select_targets(2, mined, runtime, limit=4)
    assert [t.id for t in got] == ["r2-p0", "r2-p1", "r2-p2", "r2-p3"]
    assert [t.best_similarity for t in got] == [0.2, 0.9, 0.1, 0.3]  # rare (by similarity), then the rest
    assert all(t.problem.role == "target" and t.team == "T" for t in got)
    assert len(select_targets(1, mined, runtime, limit=None)) == 5
    # a problem an earlier round put is not put again (rare ones stay rare for a while)
    again = select_targets(3, mined, runtime, limit=None, asked={"sec:2", "sec:1"})
    assert sorted(t.source for t in again) == ["poi-0:poi-0", "sec:0", "sec:3"]
    # a see-less problem keeps its lead (the see it is decided on), mined or from a file
    see = Problem(Scene(()), 1, role="connecting")
    led = [(*mined[0], [see]), *mined[1:]]
    runtime = [(runtime[0][0], runtime[0][1], {**runtime[0][2], "lead": (see,)})]
    leads = {t.source: t.lead for t in select_targets(4, led, runtime, limit=None)}
    assert leads == {"sec:0": (see,), "sec:1": (), "sec:2": (), "sec:3": (), "poi-0:poi-0": (see,)}


def test_a_round_is_presented_under_the_team_named_or_as_observed_the_observed_one(tmp_path, monkeypatch):
    """As observed, a round's experts play under the observed team's name unless --team
    named one, Expert too (acquire took an explicit --team Expert for no --team)."""
    import fakeserver.commands.run as run
    from fakeserver.commands.acquire import present_round as _present
    from fakeserver.commands.engine import ExpertSettings
    from sequences.cases.seqfile import write_sequences

    from helpers import numbered_sequence

    write_sequences(tmp_path / "sequences.jsonl", [numbered_sequence(3, team="HELIOS_base")])
    teams = []
    monkeypatch.setattr(run, "run_loop", lambda settings, *a, **k: teams.append(settings.team) or {})
    settings = ExpertSettings(expert="stub-memory", team="Expert", as_observed=True)
    _present(settings, tmp_path, None)
    _present(settings, tmp_path, None, given_team="Expert")
    _present(settings, tmp_path, None, given_team="Mine")
    _present(attrs.evolve(settings, as_observed=False), tmp_path, None)
    assert teams == ["HELIOS_base", "Expert", "Mine", "Expert"]


def test_a_mined_targets_play_mode_age_comes_from_the_secondary_game(helios_cb):
    """acquire connects a mined problem announcing its play mode as long before it as its
    own game did, after the mode it followed there (connect_problems' mode_ages and
    modes_before); a runtime problem's are not known."""
    from fakeserver.commands.acquire import _mode_history_of
    from sequences.active.acquire import Target
    from sequences.cases.problem import Problem

    ep = helios_cb.episodes[0]
    episodes = {ep.id: ep}
    i = next(k for k, c in enumerate(ep.cases) if c.action.name == "move" and c.play_mode.startswith("goal_"))
    problem = Problem(ep.cases[i].scene, ep.cases[i].time, ep.cases[i].play_mode)

    def target(source):
        return Target("r1-p0", problem, ("rare",), 0.5, ep.team, source)

    # two turns after the goal's announcement, then the move; the goal came in play
    assert _mode_history_of(target(f"{ep.id}:{i}"), episodes) == (2, "play_on")
    assert _mode_history_of(target(f"{ep.id}:0"), episodes) == (0, None)  # the game starts in before_kick_off
    assert _mode_history_of(target("runtime p3:3"), episodes) == (None, None)
    assert _mode_history_of(target(f"{ep.id}:{len(ep.cases)}"), episodes) == (None, None)
    assert _mode_history_of(target(f"{ep.id}:{i}"), {}) == (None, None)
