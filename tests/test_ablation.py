"""The ablation (sequences/experiments/ablation.py): the whole window with one component of the gap taken
from the jump, its trials in the connecting design, its figures and its report."""

from __future__ import annotations

import io
from collections import Counter

import attrs
import pytest

from expert_adapters.simulation import observed_case_base
from fakeserver.commands.engine import ExpertSettings
from fakeserver.commands.experiment import run_campaign
from sequences.cases.case import write_casebase
from sequences.cases.scene import Heard, SeenObject
from sequences.connecting.build import case_problems
from sequences.experiments import designs as X
from sequences.experiments.ablation import COMPONENTS, CONDITIONS, ablated_problems, ablation_rows


@pytest.fixture(scope="module")
def cb():
    return observed_case_base("memory", episodes=2, cycles=300, seed=0)


def _window(cb, at=120, size=20):
    cases = list(cb.episodes[0].cases[at - size + 1 : at + 1])
    # the stub's game has no hears and a body that does not tire: give every case a hear and
    # its own stamina, so that taking them away shows
    import attrs

    def players(i, objects):
        if objects is None:
            return None
        mates = [SeenObject("player", team="Stub", unum=2, dist=10.0 + i, dir=5.0 - i, dist_chg=0.1 * i, dir_chg=0.5)]
        if i < size - 3:  # one the target does not see
            mates.append(SeenObject("player", team="Stub", unum=3, dist=20.0, dir=float(i), dist_chg=0.0, dir_chg=0.2 * i))
        lines = [o for o in objects if o.kind == "line"]
        return (*(o for o in objects if o.kind != "line"), *mates, *lines)

    return [
        attrs.evolve(
            c,
            scene=attrs.evolve(
                c.scene,
                objects=players(i, c.scene.objects),
                heard=(Heard("referee", "play_on"),),
                body=attrs.evolve(c.scene.body, stamina=8000.0 - i),
            ),
        )
        for i, c in enumerate(cases)
    ]


def _by_kind(objects, kinds):
    return sorted((o for o in objects or () if o.kind in kinds), key=lambda o: (o.kind, o.name, o.dist))


@pytest.mark.parametrize("component", [*COMPONENTS, "all"])
def test_one_component_of_the_gap_comes_from_the_jump_the_rest_as_recorded(cb, component):
    whole = _window(cb)
    k = 6
    real = case_problems(whole[:-1], "context")
    got = ablated_problems(whole, k, (component,))
    assert len(got) == len(whole)
    assert got[: 19 - k] == real[: 19 - k]  # before the gap: as recorded
    assert got[-1].role == "target" and got[-1].scene == whole[-1].scene  # the target too
    last = whole[19 - k - 1]
    seen = next(c.scene.objects for c in reversed(whole[: 19 - k]) if c.scene.objects is not None)
    parts = set(COMPONENTS) if component == "all" else {component}
    target_ids = {o.identity for o in whole[-1].scene.objects}
    changed = False
    for p, c in zip(got[19 - k : 19], whole[19 - k : 19], strict=True):
        assert p.time == c.time and p.answer == c.action and p.role == "context"
        assert p.scene.heard == (() if "hears" in parts else c.scene.heard)
        assert p.scene.body == (last.scene.body if "body" in parts else c.scene.body)
        assert p.clock_stopped == ("clock" in parts or c.clock_stopped)
        if c.scene.objects is None:
            assert p.scene.objects is None
            continue
        kinds = {"ball": {"ball"}, "players": {"player"}, "landmarks": {"flag", "goal", "line"}}
        for part, which in kinds.items():
            if component in (part, "all"):
                assert _by_kind(p.scene.objects, which) == _by_kind(seen, which), part
            elif component not in ("unseen", "changes"):
                assert _by_kind(p.scene.objects, which) == _by_kind(c.scene.objects, which), part
        if component == "unseen":  # what the target sees as recorded, the rest as before the gap
            assert sorted(o.name for o in p.scene.objects) == sorted(
                [o.name for o in c.scene.objects if o.identity in target_ids]
                + [o.name for o in seen if o.identity not in target_ids]
            )
        # a see keeps rcssserver's order: landmarks, the ball, players, lines
        ranks = [{"flag": 0, "goal": 0, "ball": 1, "player": 2, "line": 3}[o.kind] for o in p.scene.objects]
        assert ranks == sorted(ranks)
        changed |= p.scene != c.scene or p.clock_stopped != c.clock_stopped
    assert changed  # each component is something the stub's game has in its gaps
    if component == "all":  # every see of the gap is the last one before it
        assert all(p.scene.objects in (None, seen) for p in got[19 - k : 19])


def test_bad_components_and_gaps_are_refused(cb):
    whole = _window(cb)
    with pytest.raises(ValueError, match="unknown component"):
        ablated_problems(whole, 3, ("smell",))
    with pytest.raises(ValueError, match="removed must be within"):
        ablated_problems(whole, 19, ("hears",))
    with pytest.raises(ValueError, match="control"):
        X.connecting_trials(cb, runs=1, per_run=3, ablate=("hears",))
    with pytest.raises(ValueError, match="unknown component"):
        X.connecting_trials(cb, runs=1, per_run=3, control=True, ablate=("smell",))


def test_the_ablation_is_a_design_of_connecting_on_the_same_picks(cb):
    plain = X.connecting_trials(cb, runs=2, per_run=10, seed=3, control=True)
    trials = X.connecting_trials(cb, runs=2, per_run=10, seed=3, control=True, ablate=("body", "all"))
    assert {t.id: t.sequence for t in trials if not t.condition.startswith("ablate-")} == {
        t.id: t.sequence for t in plain
    }
    assert Counter(t.condition for t in trials) == {
        c: 20 for c in ("with", "without", "whole", "ablate-body", "ablate-all")
    }
    units: dict = {}
    for t in trials:
        units.setdefault(t.id.rsplit("/", 1)[0], {})[t.condition] = t.sequence
    for u in units.values():
        whole, ab = u["whole"], u["ablate-body"]
        extra = dict(ab.header.extra)
        assert extra["ablated"] == "body" and ab.header.target == whole.header.target
        k = extra["removed"]
        assert ab.problems[: 19 - k] == whole.problems[: 19 - k] and ab.problems[-1] == whole.problems[-1]
        assert all(p.scene.body == whole.problems[18 - k].scene.body for p in ab.problems[19 - k : 19])
    parts = [X.shard(trials, k, 3) for k in (1, 2, 3)]
    assert all(set(Counter(t.id.rsplit("/", 1)[0] for t in p).values()) == {5} for p in parts)


def test_ablation_rows_give_each_components_cost_and_share_of_the_gap():
    whole = {"0": 0.9, "1": 0.8, "2": 0.85}
    without = {"0": 0.5, "1": 0.6, "2": 0.55}
    hears = {"0": 0.9, "1": 0.7, "2": 0.8}
    rows = ablation_rows({"whole": whole, "without": without, "ablate-hears": hears, "ablate-all": without})
    assert [r["condition"] for r in rows] == ["ablate-hears", "ablate-all"]
    h, a = rows
    assert h["f"] == pytest.approx(0.8) and h["cost"] == pytest.approx(0.05)
    assert h["share"] == pytest.approx(0.05 / 0.3) and h["gap"] == pytest.approx(0.3)
    assert h["cost_low"] <= h["cost"] <= h["cost_high"] and h["share_low"] <= h["share"] <= h["share_high"]
    assert a["share"] == pytest.approx(1.0) and a["cost"] == pytest.approx(0.3)
    assert ablation_rows({"whole": whole, "ablate-hears": hears}) == []  # no without: nothing


def _expert():
    return ExpertSettings(expert="stub-memory", players=1, team="Stub", clock="synch", timeout=120)


@pytest.mark.slow
def test_an_ablation_campaign_reports_what_each_component_costs(tmp_path):
    cb = observed_case_base("memory", episodes=1, cycles=300, seed=2)
    write_casebase(tmp_path / "cb.jsonl", cb)
    design = {
        "experiment": "connecting", "seed": 0, "case_base": str(tmp_path / "cb.jsonl"), "runs": 2,
        "per_run": 8, "alpha": 0.05, "window": 20, "remove": [1, 10], "score": "last", "control": True,
        "ablate": ["body", "all"],
    }  # fmt: skip
    data = run_campaign(design, cb, tmp_path / "c", _expert(), progress=False, out=io.StringIO())
    scores = data["scores"]
    assert {k: v["scored"] for k, v in scores.items()} == {
        f"connecting/{c}": 16 for c in ("with", "without", "whole", "ablate-body", "ablate-all")
    }
    rows = scores["connecting/whole"]["ablation"]["paper_f"]
    assert [r["component"] for r in rows] == ["body", "all"]
    for r in rows:
        f = scores[f"connecting/{r['condition']}"]["paper_f"]["mean"]
        assert r["f"] == pytest.approx(f)
        assert r["cost"] == pytest.approx(scores["connecting/whole"]["paper_f"]["mean"] - f)
    report = (tmp_path / "c" / "report.md").read_text()
    assert "## Ablation: the whole window with one component of the removed cases taken from the jump" in report
    assert "| ablated: body |" in report and "| ablated: every component |" in report and "| body | " in report
    assert report.index("| none removed (control) |") < report.index("| ablated: body |")


def test_the_ablate_option_is_checked(tmp_path, capsys):
    from fakeserver.commands.cli import main

    cb = observed_case_base("memory", episodes=1, cycles=30, seed=0)
    write_casebase(tmp_path / "cb.jsonl", cb)
    base = ["experiment", "connecting", "--case-base", str(tmp_path / "cb.jsonl"), "--expert", "stub-memory"]
    assert main([*base, "--ablate", "smell", "-o", str(tmp_path / "a")]) == 2
    assert "smell" in capsys.readouterr().err
    assert main([*base, "--ablate", "--no-control", "-o", str(tmp_path / "b")]) == 2
    assert "--control" in capsys.readouterr().err
    assert main([*base, "--ablate-from", "connector", "-o", str(tmp_path / "c")]) == 2
    assert "--ablate too" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists() and not (tmp_path / "c").exists()
    assert len(CONDITIONS) == len(COMPONENTS) + 1


def test_a_component_can_come_from_the_connector_instead(cb):
    whole = _window(cb)
    k = 5
    # a donor of 3 steps (fewer than the gap's 5): the gap's last 3 cycles take theirs, the
    # first 2 the case before the gap's
    donor = [attrs.evolve(p, role="connecting") for p in case_problems(cb.episodes[1].cases[50:53], "connecting")]
    got = ablated_problems(whole, k, ("body", "ball"), donor=donor)
    last = whole[19 - k - 1]
    seen = next(c.scene.objects for c in reversed(whole[: 19 - k]) if c.scene.objects is not None)
    for i, (p, c) in enumerate(zip(got[19 - k : 19], whole[19 - k : 19], strict=True)):
        src = None if i < 2 else donor[i - 2].scene
        assert p.scene.body == (last.scene.body if src is None else src.body)
        if c.scene.objects is not None:
            want = _by_kind(seen if src is None else src.objects, {"ball"})
            assert _by_kind(p.scene.objects, {"ball"}) == want
        assert p.scene.heard == c.scene.heard and p.clock_stopped == c.clock_stopped
    # the design: the donor is the pick's connecting steps
    plain = X.connecting_trials(cb, runs=1, per_run=6, seed=2, control=True, ablate=("ball",))
    donated = X.connecting_trials(cb, runs=1, per_run=6, seed=2, control=True, ablate=("ball",), ablate_from="connector")
    by_id = {t.id: t.sequence for t in donated}
    differ = 0
    for t in plain:
        if t.condition != "ablate-ball":
            assert by_id[t.id] == t.sequence  # the rest is the same design
            continue
        w = by_id[t.id.replace("ablate-ball", "with")]
        steps = [p for p in w.problems if p.role == "connecting"]
        k = dict(t.sequence.header.extra)["removed"]
        mine = by_id[t.id].problems[19 - k : 19]
        for j, p in enumerate(mine):
            back = k - j  # cycles before the target
            if back <= len(steps) and p.scene.objects is not None:
                assert _by_kind(p.scene.objects, {"ball"}) == _by_kind(steps[-back].scene.objects, {"ball"})
        differ += by_id[t.id] != t.sequence
    assert differ >= 3
    with pytest.raises(ValueError, match="ablate_from"):
        X.connecting_trials(cb, runs=1, per_run=3, control=True, ablate=("body",), ablate_from="elsewhere")
