"""The learner's curve (``fakeserver experiment learning``, sequences.active.learning): the grown
search against the search of the grown case base, what the active arm asks, the curves and
their summary, and the campaign end to end with the memory stub as the expert."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter

import attrs
import numpy as np
import pytest

from sequences.active.learning import (
    Learner,
    Nearest,
    curves,
    draw_order,
    eligible_positions,
    measure,
    paper_f,
    rank_for_asking,
    steps_of,
    summary,
)
from sequences.cases.case import CaseBase, Episode
from sequences.store.search import CaseIndex

from paths import DATA, ROOT

TRACE = DATA / "helios_base_l_7.jsonl.gz"


@pytest.fixture(scope="module")
def game():
    from fakeserver.bridge.importer import import_any

    cb, _reports = import_any([str(TRACE)])
    return cb.episodes[0]


def _part(e, a: float, b: float, name: str) -> Episode:
    n = len(e.cases)
    eid = f"{e.id}-{name}"
    cases = tuple(attrs.evolve(c, episode=eid, index=i) for i, c in enumerate(e.cases[int(a * n) : int(b * n)]))
    return Episode(eid, cases, e.team, e.side, e.unum, e.version)


def test_the_grown_search_finds_what_the_grown_case_base_finds_or_better(game):
    """The first case base searched once, merged with each step's added cases: never less
    similar than searching the grown case base itself, never more than scoring every case,
    and the same decisions of the learner in (nearly) every test case."""
    first, step1, step2 = _part(game, 0.0, 0.15, "a"), _part(game, 0.3, 0.4, "b"), _part(game, 0.5, 0.55, "c")
    test = [(c, game.team) for c in _part(game, 0.8, 0.82, "t").cases]
    k = 3
    near = Nearest.search(CaseIndex(CaseBase((first,))), test, k)
    near = near.grown(CaseIndex(CaseBase((step1,))), test).grown(CaseIndex(CaseBase((step2,))), test)
    union = CaseIndex(CaseBase((first, step1, step2)))
    assert len(near.cases) == len(union)
    same = 0
    for i, (case, team) in enumerate(test):
        got = near.matches(i, k)
        want = union.nearest(case.scene, team, k=k)
        exact = union.brute_force(case.scene, team, k=k)
        assert len(got) == len(want) == k
        assert all(g.similarity >= w.similarity - 1e-12 for g, w in zip(got, want, strict=True))
        assert all(g.similarity <= x.similarity + 1e-12 for g, x in zip(got, exact, strict=True))
        # the positions are the grown case base's: the case found is the one there
        assert all(union.cases[m.position].key == m.case.key for m in got)
        same += [m.position for m in got] == [m.position for m in want]
    assert same >= 0.9 * len(test)
    learner = Learner("k3", 3, 0.85)
    from sequences.active.imitation import Imitator, offline_evaluation

    direct = offline_evaluation(Imitator(union, 0.85, 3), test)
    grown = measure(learner, test, near)
    # coverage from the best similarities found, never below the grown case base's own search
    assert grown["coverage"] == pytest.approx(float(np.mean(near.best() >= 0.85)))
    assert grown["coverage"] >= direct.coverage
    assert set(grown["f"]) == {s.action for s in direct.evaluation.scores}


def test_the_active_arm_asks_the_rare_first_then_the_least_covered():
    best = np.array([0.9, 0.2, 0.5, 0.95, 0.1, 0.6, 0.3])
    actions = ["dash", "dash", "kick", "turn", "dash", "kick", "turn"]
    counts = Counter({"dash": 90, "turn": 8, "kick": 2})  # kick 2%, turn 8%
    cand = np.array([0, 1, 2, 3, 5, 6])  # 4 was asked before
    got = rank_for_asking(best, actions, counts, cand, 4, threshold=0.55, rare_below=0.05, rare_share=0.5)
    # two rare (kick) at most, least covered first; then the lowest similarity of the rest
    assert got == [(2, ("rare", "uncovered")), (5, ("rare",)), (1, ("uncovered",)), (6, ("uncovered",))]
    # a rare share of 0 still asks one rare problem where there is one, as acquire does
    got = rank_for_asking(best, actions, counts, cand, 3, threshold=0.55, rare_below=0.05, rare_share=0.0)
    assert [p for p, _r in got] == [2, 1, 6]
    # more than there is: every candidate, none twice; above T says least covered
    got = rank_for_asking(best, actions, counts, cand, 10, threshold=0.55, rare_below=0.05)
    assert sorted(p for p, _r in got) == cand.tolist() and dict(got)[3] == ("least covered",)


def test_selecting_by_uncertainty_asks_where_the_nearest_cases_disagree():
    """The vote margin of the k nearest (by similarity), and the rest of a step taken by it."""
    from sequences.active.learning import vote_margins
    from sequences.cases.case import Case
    from sequences.cases.problem import Action
    from sequences.cases.scene import Scene

    dash, turn, kick = Action("dash", (80.0,)), Action("turn", (30.0,)), Action("kick", (50.0, 0.0))
    cases = tuple(Case(Scene(), a, 0) for a in (dash, turn, dash, kick))
    pos = np.array([[0, 2, -1], [0, 1, 3], [1, 3, -1], [-1, -1, -1]])
    sim = np.array([[0.9, 0.8, -np.inf], [0.5, 0.4, 0.1], [0.6, 0.6, -np.inf], [-np.inf] * 3])
    m = vote_margins(Nearest(pos, sim, cases), 3)
    assert m == pytest.approx([1.0, (0.5 - 0.4) / 1.0, 0.0, 0.0])
    best = np.array([0.95, 0.2, 0.9, 0.1])
    got = rank_for_asking(best, ["dash"] * 4, Counter({"dash": 10}), np.arange(4), 3, 0.5, 0.05, margin=m)
    # the least sure first (ties by similarity), uncovered said where it is below T
    assert got == [(3, ("uncovered", "uncertain")), (2, ("uncertain",)), (1, ("uncovered", "uncertain"))]


def test_the_steps_and_the_draws():
    assert steps_of([250, 500, 1000, 2000]) == [(250, 250), (500, 250), (1000, 500), (2000, 1000)]
    for bad in ([], [0, 10], [10, 10], [20, 10]):
        with pytest.raises(ValueError):
            steps_of(bad)
    e = eligible_positions(100, 0.3, seed=4)
    assert len(e) == 30 and np.all(np.diff(e) > 0) and np.array_equal(e, eligible_positions(100, 0.3, seed=4))
    assert not np.array_equal(e, eligible_positions(100, 0.3, seed=5))
    assert np.array_equal(eligible_positions(7, 1.0, seed=1), np.arange(7))
    d = draw_order(e, 4, "random")
    assert sorted(d.tolist()) == e.tolist() and not np.array_equal(d, e)
    assert np.array_equal(draw_order(e, 4, "in-order"), e)
    with pytest.raises(ValueError):
        eligible_positions(10, 0.0, seed=0)


def _row(arm, seed, size, f, kick=0.0):
    m = {"global_f": f, "f": {"dash": f, "kick": kick}, "coverage": 0.5, "sweep": []}
    return {"arm": arm, "seed": seed, "size": size, "added": size, "learners": {"k1": m}}


def test_the_curves_and_their_summary():
    """Planted rows: the means, the intervals (Student's t over seeds) and the summary's
    difference and apartness worked out by hand."""
    base = {"k1": {"global_f": 0.4, "f": {"dash": 0.4}, "coverage": 0.5}}
    rows = [_row("passive", s, 100, f) for s, f in enumerate([0.40, 0.42, 0.44])]
    rows += [_row("active", s, 100, f, kick=0.5) for s, f in enumerate([0.50, 0.51, 0.52])]
    rows += [_row("random", s, 100, f) for s, f in enumerate([0.41, 0.45, 0.43])]
    c = curves(rows, base)["k1"]
    assert [p["size"] for p in c["active"]] == [0, 100]
    act = c["active"][1]["global_f"]
    # mean 0.51, sd 0.01, t(2, 0.975) = 4.303: half width 0.0248
    assert act["mean"] == pytest.approx(0.51) and act["high"] - act["mean"] == pytest.approx(4.3027 * 0.01 / 3**0.5, rel=1e-3)
    s = summary(c)
    assert s["size"] == 100 and s["active_minus_passive"] == pytest.approx(0.09)
    assert s["intervals_apart"] is True  # [0.485, 0.535] against [0.370, 0.470]
    assert s["random_minus_passive_apart"] is False
    assert s["active_minus_passive_by_action"]["kick"] == pytest.approx(0.5)
    one = summary(curves([_row("passive", 0, 100, 0.4), _row("active", 0, 100, 0.6)], base)["k1"])
    assert one["intervals_apart"] is None  # one seed: no interval


def test_global_f_over_the_papers_actions_leaves_move_and_none_out():
    """A move the test holds twice and a none the learner never answers move global F by
    themselves; the figure over dash, turn and kick does not see them."""
    m = {"global_f": 0.0, "f": {"dash": 0.6, "turn": 0.3, "kick": 0.0, "move": 1.0, "none": 0.0}, "coverage": 0.5}
    assert paper_f(m) == pytest.approx(0.3)
    assert paper_f({"f": {"dash": 0.5, "move": 1.0}}) == pytest.approx(0.5)  # the paper's actions the test holds
    rows = []
    for s in range(3):  # active gains move (every-action F up), loses on turn (the paper's F down)
        rows.append({"arm": "passive", "seed": s, "size": 100, "added": 100, "learners": {"k1": {
            "global_f": (0.6 + 0.4 + 0.0) / 3, "f": {"dash": 0.6, "turn": 0.4 + 0.01 * s, "move": 0.0}, "coverage": 0.5}}})
        rows.append({"arm": "active", "seed": s, "size": 100, "added": 100, "learners": {"k1": {
            "global_f": (0.6 + 0.2 + 1.0) / 3, "f": {"dash": 0.6, "turn": 0.2 + 0.01 * s, "move": 1.0}, "coverage": 0.5}}})
    c = curves(rows, {"k1": {"global_f": 0.3, "f": {"dash": 0.6, "turn": 0.0, "move": 0.0}, "coverage": 0.4}})["k1"]
    assert c["active"][0]["paper_f"]["mean"] == pytest.approx(0.3)  # the baseline point
    assert c["active"][1]["paper_f"]["mean"] == pytest.approx((0.6 + 0.21) / 2)
    s = summary(c)
    assert s["active_minus_passive"] == pytest.approx(0.8 / 3)  # (0.6 + 0.2 + 1.0) / 3 - (0.6 + 0.4) / 3
    assert s["paper_actions"]["active_minus_passive"] == pytest.approx(-0.1)
    assert s["paper_actions"]["intervals_apart"] is True


def _cmd(tmp_path, parts, camp, *extra):
    first, pool, test = parts
    return [sys.executable, "-m", "fakeserver", "experiment", "learning", "--case-base", first, "--pool", pool,
            "--test", test, "--expert", "stub-memory", "-o", str(camp), *extra]  # fmt: skip


@pytest.fixture(scope="module")
def parts(tmp_path_factory, game):
    from sequences.cases.case import write_casebase

    d = tmp_path_factory.mktemp("learning")
    out = []
    for a, b, name in ((0.0, 0.15, "first"), (0.2, 0.35, "pool"), (0.8, 0.85, "test")):
        path = d / f"{name}.jsonl"
        write_casebase(path, CaseBase((_part(game, a, b, name),)))
        out.append(str(path))
    return out


@pytest.fixture(scope="module")
def runtime(tmp_path_factory, game, parts):
    """A runtime problems file, as `fakeserver imitate --log-uncovered` writes it: the four
    stimuli of the game's 60-70% that the first case base covers least."""
    from sequences.active.mining import ProblemOfInterest, ProblemsWriter
    from sequences.cases.case import read_casebase
    from sequences.cases.problem import Problem

    index = CaseIndex(read_casebase(parts[0]))
    seen = [c for c in _part(game, 0.6, 0.7, "r").cases if c.scene.objects is not None]
    least = sorted(seen, key=lambda c: index.best_similarity(c.scene, game.team))[:4]
    path = tmp_path_factory.mktemp("runtime") / "runtime.jsonl"
    with ProblemsWriter(path, {"source": "runtime", "team": game.team}) as out:
        for k, c in enumerate(least):
            sim = index.best_similarity(c.scene, game.team)
            out.write(ProblemOfInterest(f"runtime:{game.team}_l_7", k, c.time, ("uncovered",), sim, None, "none", 0.0,
                                        game.team), Problem(c.scene, c.time, c.play_mode))  # fmt: skip
    return str(path)


def test_a_learning_campaign_with_the_memory_stub(tmp_path, parts, runtime):
    """Every arm, two seeds, two sizes, end to end: the steps' folders, what each arm added,
    the report with its summary and plots; resumed, it is kept; a folder with a campaign is
    refused without --resume."""
    from sequences.cases.case import read_casebase

    camp = tmp_path / "camp"
    cmd = _cmd(tmp_path, parts, camp, "--sizes", "10", "25", "--seeds", "2", "--problems", runtime)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr + r.stdout
    assert "global F active minus passive" in r.stdout
    rep = json.loads((camp / "report.json").read_text())
    s = rep["summary"]
    assert s["learner"] == "k1" and s["size"] == 25
    assert isinstance(s["active_minus_passive"], float) and s["intervals_apart"] in (True, False)
    for learner in ("k1", "k5 weighted"):
        for arm in ("passive", "active", "random"):
            pts = rep["curves"][learner][arm]
            assert [p["size"] for p in pts] == [0, 10, 25] and pts[2]["seeds"] == 2
    pool = read_casebase(parts[1]).episodes[0]
    # passive: the pool's cases with their recorded actions; the seeds drew other ones
    chosen = {}
    for seed in (0, 1):
        step = camp / "units" / f"passive-s{seed}" / "size-10"
        picks = json.loads((step / "chosen.json").read_text())["chosen"]
        chosen[seed] = [p for p, _r in picks]
        added = read_casebase(step / "added.jsonl").cases
        assert len(added) == 10
        assert [c.action for c in added] == [pool.cases[p].action for p in chosen[seed]]
    assert chosen[0] != chosen[1]
    # random: the passive arm's draws, put to the expert
    rnd = json.loads((camp / "units" / "random-s0" / "size-10" / "chosen.json").read_text())["chosen"]
    assert [p for p, _r in rnd] == chosen[0]
    # active: the rare problems first (the shared game's kicks and moves are rare), none twice
    a1 = json.loads((camp / "units" / "active-s0" / "size-10" / "chosen.json").read_text())["chosen"]
    a2 = json.loads((camp / "units" / "active-s0" / "size-25" / "chosen.json").read_text())["chosen"]
    assert a1[0][1][0] == "rare" and {pool.cases[p].action.name for p, r in a1 if "rare" in r} <= {"kick", "move", "tackle", "catch"}
    assert len(a1) == 10 and len(a2) == 15 and not {p for p, _r in a1} & {p for p, _r in a2}
    done = json.loads((camp / "units" / "active-s0" / "size-10" / "done.json").read_text())
    assert done["targets"] == 10 and done["rare_answered"]["kick"]["answered_so"] > 0
    # the runtime problems, less covered than the pool's, asked in the first step (after the rare)
    assert done["runtime"] == 4 and sorted(p for p, _r in a1)[-4:] == list(range(len(pool.cases), len(pool.cases) + 4))
    put = [json.loads(x) for x in (camp / "units" / "active-s0" / "size-10" / "problems.jsonl").read_text().splitlines()[1:]]
    assert sum(p["episode"].startswith("runtime ") for p in put) == 4
    assert done["added"] == 10 and done["cases"] == len(read_casebase(parts[0]).cases) + 10
    md = (camp / "report.md").read_text()
    assert "active arm's global F" in md and "| active | 25 |" in md
    assert (camp / "learning-k1.png").exists()
    again = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("done before, kept") == 6  # each arm and seed, whole
    assert json.loads((camp / "report.json").read_text())["curves"] == rep["curves"]
    # a step interrupted (its done.json not written): done again from its start, the one before kept
    (camp / "units" / "active-s1" / "size-25" / "done.json").unlink()
    again = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    assert "active seed 1 size 10: done before, kept" in again.stdout and "active seed 1 size 25: 25 cases added" in again.stdout
    assert json.loads((camp / "report.json").read_text())["curves"] == rep["curves"]
    # extended by an arm: the active arm's problems with their recorded actions; nothing done redone
    more = subprocess.run([*cmd, "--resume", "--arms", "passive", "active", "random", "active-recorded"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)  # fmt: skip
    assert more.returncode == 0, more.stderr
    assert more.stdout.count("done before, kept") == 6 and "active-recorded seed 1 size 25: 21 cases added" in more.stdout
    for size in (10, 25):
        rec = camp / "units" / "active-recorded-s0" / f"size-{size}"
        act = camp / "units" / "active-s0" / f"size-{size}"
        assert json.loads((rec / "chosen.json").read_text()) == json.loads((act / "chosen.json").read_text())
        # (a runtime problem has no recorded action: it adds nothing here)
        picks = [p for p, _r in json.loads((rec / "chosen.json").read_text())["chosen"] if p < len(pool.cases)]
        assert [c.action for c in read_casebase(rec / "added.jsonl").cases] == [pool.cases[p].action for p in picks]
    ext = json.loads((camp / "report.json").read_text())
    assert ext["curves"]["k1"]["active"] == rep["curves"]["k1"]["active"]
    assert "active_recorded_minus_passive" in ext["summary"] and "active_minus_active_recorded" in ext["summary"]
    refused = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert refused.returncode == 2 and "--resume" in refused.stderr
    other = subprocess.run([*cmd, "--resume", "--sizes", "20", "60"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert other.returncode == 2 and "other options" in other.stderr


def test_a_sharded_learning_campaign_merges_to_the_whole(tmp_path, parts):
    """The (arm, seed) units split in two parts; merged, the report is the whole campaign's."""
    base = ["--sizes", "30", "60", "--seeds", "3", "--arms", "passive"]
    whole = tmp_path / "whole"
    r = subprocess.run(_cmd(tmp_path, parts, whole, *base), capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    for k in (1, 2):
        r = subprocess.run(_cmd(tmp_path, parts, tmp_path / f"part{k}", *base, "--shard", f"{k}/2"),
                           capture_output=True, text=True, timeout=300, cwd=ROOT)  # fmt: skip
        assert r.returncode == 0, r.stderr
    units = {k: sorted(p.name for p in (tmp_path / f"part{k}" / "units").iterdir()) for k in (1, 2)}
    assert units == {1: ["passive-s0", "passive-s2"], 2: ["passive-s1"]}
    merged = tmp_path / "merged"
    r = subprocess.run([sys.executable, "-m", "fakeserver", "experiment", "merge", str(tmp_path / "part1"),
                        str(tmp_path / "part2"), "-o", str(merged)], capture_output=True, text=True, timeout=120, cwd=ROOT)  # fmt: skip
    assert r.returncode == 0, r.stderr
    got, want = (json.loads((f / "report.json").read_text()) for f in (merged, whole))
    assert got["curves"] == want["curves"]
    # the report made again from the folder is the same
    r = subprocess.run([sys.executable, "-m", "fakeserver", "experiment", "report", str(merged)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads((merged / "report.json").read_text())["curves"] == want["curves"]


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--sizes", "50", "20"], "--sizes: the sizes are positive and increasing"),
        (["--seeds", "0"], "--seeds must be at least 1"),
        (["--pool-share", "1.5"], "--pool-share"),
        (["--shard", "3/2"], "--shard"),
        (["--arms", "passive", "active-recorded"], "--arms: active-recorded takes the active arm's problems"),
    ],
)
def test_bad_options_are_one_line(tmp_path, parts, extra, says):
    r = subprocess.run(_cmd(tmp_path, parts, tmp_path / "c", *extra), capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2 and says in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "c").exists()


def test_a_bad_pool_file_is_named(tmp_path, parts):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"kind": "casebase", "format": "rcss-fakeserver/casebase", "format_version": 1, "episodes": 1}\n{"kind": "episode", "id": 3\n')
    r = subprocess.run(_cmd(tmp_path, [parts[0], str(bad), parts[2]], tmp_path / "c"), capture_output=True, text=True,
                       timeout=60, cwd=ROOT)  # fmt: skip
    assert r.returncode != 0 and "bad.jsonl" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "c").exists()


def test_own_history_presents_each_pool_problem_after_its_own_recorded_cycles(tmp_path, parts, runtime):
    """--present own-history: no connection, each pool problem after its own --context
    recorded cycles, as the player who faced it; a runtime problem (no history) connected."""
    from sequences.cases.case import read_casebase
    from sequences.cases.seqfile import read_sequences

    camp = tmp_path / "oh"
    r = subprocess.run(_cmd(tmp_path, parts, camp, "--sizes", "12", "--seeds", "1", "--arms", "active", "--present",
                            "own-history", "--context", "3", "--problems", runtime, "--select", "uncertain"),
                       capture_output=True, text=True, timeout=300, cwd=ROOT)  # fmt: skip
    assert r.returncode == 0, r.stderr
    step = camp / "units" / "active-s0" / "size-12"
    pool = read_casebase(parts[1]).episodes[0]
    seqs = read_sequences(step / "sequences.jsonl")
    own = [s for s in seqs if dict(s.header.extra).get("own_history")]
    done = json.loads((step / "done.json").read_text())
    assert len(seqs) == 12 and len(own) == 12 - done["runtime"]  # a runtime problem connected
    for s in own:
        i = int(s.header.target.rpartition(":")[2])
        assert [p.role for p in s.problems] == ["context"] * min(3, i) + ["target"]
        assert [p.time for p in s.problems] == [c.time for c in pool.cases[max(0, i - 3) : i + 1]]
        assert s.problems[-1].answer == pool.cases[i].action
    assert done["added"] == 12
    assert done["reasons"].get("uncertain", 0) > 0  # selected by how little the nearest cases agree
