"""What a learner that knows its own last action would make of a learning campaign's case bases.

`fakeserver experiment learning` measures the imitator, whose problem is the see and the
sense_body of one cycle. An expert with a world model decides on more than that (helios-base
runs a dash for many cycles, turns in runs, moves some cycles after a goal): the same scene
is answered differently after a dash than after a turn. This script re-measures a finished
campaign folder with the same learners restricted to the cases whose previous body action is
the test case's own previous action (the agent's own last action, which an imitator knows
at run time; offline it is the recorded one, as if the imitator had acted as the expert did
one cycle before: an upper bound on what it would get from its own), beside the plain
learners (which must equal the campaign's own figures: the script's check on itself).

A case's previous action: in a recorded episode (the first case base, the test, the pool's
cases a passive or active-recorded step added), the one before it; in a case the expert
answered (active, random), the expert's own answer in the cycle before the target in the
presented sequence (from the step's case log). The learners search the cases of the grown
case base with the test case's previous action (one search a previous action, the first
case base's merged with each step's, as the campaign grows its own; none with it: the
plain nearest). Prints global F, over the paper's actions (dash, turn, kick) and per action,
the curves (mean over seeds) and active minus passive at the largest size; writes
bench/results/learner_history-CAMPAIGN.json (CAMPAIGN: the folder's name).

    python bench/learner_history.py CAMPAIGN [--root DIR_THE_CAMPAIGN_RAN_IN] [--arms passive active]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from results_file import write_results  # noqa: E402

from fakeserver.commands.daemons import case_logs_of  # noqa: E402
from fakeserver.commands.experiment_learning import _learners  # noqa: E402
from sequences.active.imitation import Imitator, labelled_cases  # noqa: E402
from sequences.active.learning import ARMS, Nearest, measure, paper_f, steps_of  # noqa: E402
from sequences.cases.case import CaseBase, read_casebase  # noqa: E402
from sequences.cases.caselog import read_caselog  # noqa: E402
from sequences.experiments.evaluation import evaluate  # noqa: E402
from sequences.experiments.scoring import mean_interval  # noqa: E402
from sequences.store.search import CaseIndex  # noqa: E402

_ASKED = re.compile(r"^\w[\w-]*: round \d+, (?P<seq>\S+) step (?P<step>\d+) \(target\)")
_OBSERVED = re.compile(r"^observed: (?P<ep>.+):(?P<ix>\d+)$")


def previous_in_episodes(cb: CaseBase) -> list[str]:
    """Each case's previous body action in its episode (flat order; ``none`` for the first)."""
    out = []
    for e in cb.episodes:
        last = "none"
        for c in e.cases:
            out.append(last)
            last = c.action.name
    return out


def load(paths: list[str], root: Path) -> CaseBase:
    from fakeserver.bridge.importer import import_any

    cb, _reports = import_any([str(root / p) for p in paths])
    return cb


def previous_of_added(step_dir: Path, added: CaseBase, pool_prev: dict) -> list[str]:
    """The previous action of each case a step added (flat order)."""
    records = None
    out = []
    for c in (c for e in added.episodes for c in e.cases):
        src = c.source or ""
        m = _OBSERVED.match(src)
        if m:
            out.append(pool_prev.get((m["ep"], int(m["ix"])), "none"))
            continue
        m = _ASKED.match(src)
        if m is None:
            raise ValueError(f"{step_dir / 'added.jsonl'}: a case's source names neither a pool case nor a sequence: {src!r}")
        if records is None:
            records = defaultdict(dict)
            for path in case_logs_of(step_dir / "cases.jsonl"):
                for rec in read_caselog(path).cases:
                    records[rec.sequence][rec.step] = rec.action.name  # the last presentation's
        out.append(records.get(m["seq"], {}).get(int(m["step"]) - 1, "none"))
    return out


class ByPrevious:
    """The nearest cases of each test case among those with its previous action: one search
    a previous action (the test cases with it against the case base's cases with it), grown
    step by step as the campaign grows its own."""

    def __init__(self, cb: CaseBase, prev: list[str], test, test_prev: list[str], k: int) -> None:
        self.k, self.test, self.test_prev = k, test, test_prev
        self.rows = {a: [i for i, p in enumerate(test_prev) if p == a] for a in sorted(set(test_prev))}
        self.near = {a: Nearest.search(_index_of(cb, prev, a), [test[i] for i in rows], k) for a, rows in self.rows.items()}

    def copy(self) -> ByPrevious:
        other = object.__new__(ByPrevious)
        other.__dict__.update(self.__dict__)
        other.near = dict(self.near)
        return other

    def grow(self, added: CaseBase, prev: list[str]) -> None:
        for a, rows in self.rows.items():
            part = _index_of(added, prev, a)
            if len(part):
                self.near[a] = self.near[a].grown(part, [self.test[i] for i in rows])

    def measure(self, learner, plain: Nearest) -> dict:
        imitator = Imitator(None, learner.threshold, learner.k, learner.adapt)  # type: ignore[arg-type]
        decided = [None] * len(self.test)
        for a, rows in self.rows.items():
            near = self.near[a]
            for j, i in enumerate(rows):
                matches = near.matches(j, learner.k) or plain.matches(i, learner.k)  # none with it: the plain nearest
                decided[i] = imitator.decide_from(self.test[i][0].scene, matches).action.name
        ev = evaluate([(c.action.name, d) for (c, _t), d in zip(self.test, decided, strict=True)])
        return {"global_f": ev.global_f, "f": {s.action: s.f for s in ev.scores}}


def _index_of(cb: CaseBase, prev: list[str], action: str) -> CaseIndex:
    """A case base's cases whose previous action is ``action``, indexed (one episode a team)."""
    from sequences.cases.case import Episode

    flat = [(e, c) for e in cb.episodes for c in e.cases]
    by_team: dict = {}
    for (e, c), p in zip(flat, prev, strict=True):
        if p == action:
            by_team.setdefault(e.team, []).append(c)
    return CaseIndex(CaseBase(tuple(Episode(f"after-{action}-{t}", tuple(cs), t, source="by previous action")
                                    for t, cs in sorted(by_team.items(), key=lambda kv: str(kv[0])))))  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaign", type=Path)
    ap.add_argument("--root", type=Path, default=None, help="where the campaign's input paths are relative to (default: here)")
    ap.add_argument("--arms", nargs="+", default=None, help="arms to measure (default: every arm the folder has)")
    args = ap.parse_args()
    camp = args.campaign
    if not (camp / "campaign.json").is_file():
        raise SystemExit(f"{camp}: not a campaign folder (no campaign.json)")
    design = json.loads((camp / "campaign.json").read_text())["design"]
    if design.get("experiment") != "learning":
        raise SystemExit(f"{camp}: a {design.get('experiment')} campaign, not a learning one")
    root = args.root or Path.cwd()
    started = time.monotonic()
    first = load([design["case_base"]], root)
    test_cb = load(design["test"], root)
    pool = load(design["pool"], root)
    pool_prev = dict(zip(((e.id, c.index) for e in pool.episodes for c in e.cases), previous_in_episodes(pool), strict=True))
    test = labelled_cases(test_cb)
    test_prev = previous_in_episodes(test_cb)
    learners = _learners(design)
    kmax = max(lr.k for lr in learners)
    base_near = Nearest.search(CaseIndex(first), test, kmax)
    first_prev = previous_in_episodes(first)
    base_by = ByPrevious(first, first_prev, test, test_prev, kmax)
    print(f"first case base {len(first.cases)} cases, test {len(test)} "
          f"({time.monotonic() - started:.0f} s)", flush=True)  # fmt: skip
    arms = [a for a in ARMS if (args.arms is None or a in args.arms) and any((camp / "units").glob(f"{a}-s*"))]
    rows = []
    base = {lr.name: {"plain": measure(lr, test, base_near), "history": base_by.measure(lr, base_near)} for lr in learners}
    for arm in arms:
        for ud in sorted((camp / "units").glob(f"{arm}-s*"), key=lambda p: int(p.name.rsplit("-s", 1)[1])):
            seed = int(ud.name.rsplit("-s", 1)[1])
            near, by = base_near, base_by.copy()
            for size, _more in steps_of(design["sizes"]):
                sd = ud / f"size-{size}"
                if not (sd / "done.json").exists():
                    break
                done = json.loads((sd / "done.json").read_text())
                added = read_casebase(sd / "added.jsonl")
                if len(added.cases):
                    near = near.grown(CaseIndex(added), test)
                    by.grow(added, previous_of_added(sd, added, pool_prev))
                row = {"arm": arm, "seed": seed, "size": size, "learners": {}}
                for lr in learners:
                    plain = measure(lr, test, near)
                    if abs(plain["global_f"] - done["learners"][lr.name]["global_f"]) > 1e-9:
                        raise SystemExit(f"{sd}: the plain learner {lr.name} gives {plain['global_f']:.4f}, "
                                         f"the campaign {done['learners'][lr.name]['global_f']:.4f}")  # fmt: skip
                    row["learners"][lr.name] = {"plain": plain, "history": by.measure(lr, near)}
                rows.append(row)
                h = row["learners"][learners[0].name]["history"]
                print(f"{arm} seed {seed} size {size}: with the last action global F {h['global_f']:.3f}, "
                      f"paper {paper_f(h):.3f} ({time.monotonic() - started:.0f} s)", flush=True)  # fmt: skip
    out = {"campaign": str(camp), "baseline": base, "curves": {}, "summary": {}}
    print()
    for lr in learners:
        b = base[lr.name]
        print(f"learner {lr.name}: first case base, plain global F {b['plain']['global_f']:.3f} (paper {paper_f(b['plain']):.3f}), "
              f"with the last action {b['history']['global_f']:.3f} (paper {paper_f(b['history']):.3f})")  # fmt: skip
        curves = out["curves"][lr.name] = {}
        for kind in ("plain", "history"):
            for arm in arms:
                pts = []
                for size in design["sizes"]:
                    at = [r["learners"][lr.name][kind] for r in rows if r["arm"] == arm and r["size"] == size]
                    if at:
                        pts.append({"size": size, "seeds": len(at), "global_f": mean_interval([m["global_f"] for m in at]),
                                    "paper_f": mean_interval([paper_f(m) for m in at]),
                                    "f": {a: float(np.mean([m["f"].get(a, 0.0) for m in at])) for a in sorted({a for m in at for a in m["f"]})}})  # fmt: skip
                curves.setdefault(kind, {})[arm] = pts
                print(f"  {kind:8s} {arm:16s} " + "  ".join(
                    f"{p['size']}: {p['global_f']['mean']:.3f} / {p['paper_f']['mean']:.3f}" for p in pts))  # fmt: skip
        for kind in ("plain", "history"):
            c = curves[kind]
            if "active" in c and "passive" in c and c["active"] and c["passive"]:
                a, p = c["active"][-1], c["passive"][-1]
                if a["size"] == p["size"]:
                    d = {"size": a["size"], "active_minus_passive": a["global_f"]["mean"] - p["global_f"]["mean"],
                         "paper_active_minus_passive": a["paper_f"]["mean"] - p["paper_f"]["mean"]}  # fmt: skip
                    out["summary"].setdefault(lr.name, {})[kind] = d
                    print(f"  {kind}: at {a['size']} active minus passive, global F {d['active_minus_passive']:+.3f}, "
                          f"over dash, turn and kick {d['paper_active_minus_passive']:+.3f}")  # fmt: skip
    write_results(f"learner_history-{camp.name}.json", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
