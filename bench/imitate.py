"""The imitation agent's decision at the paper's scale, and the offline evaluation's rate.

The issue's goals: one decision within the cycle, at most 10 ms on a 150,000-case base; the
offline evaluation of 7,000 test cases against 150,000 cases in under 30 s. The case base is
``bench/search.py``'s (the shared traces and jittered copies of them); the stimuli are its
cases perturbed the same way (what a player meets is near what was recorded, never the same).
A decision is :meth:`sequences.active.imitation.Imitator.decide`: the search, the vote (``--k``) and
the adaptation. Prints medians and p99 per decision (ms) for k = 1 and k = 5, the offline
rate (ms a test case, and what 7,000 would take), writes bench/results/imitate.json.

    python bench/imitate.py [--cases 150000] [--decisions 300] [--offline 1000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from results_file import write_results  # noqa: E402
from search import build, jitter  # noqa: E402

from sequences.active.imitation import Imitator, offline_evaluation  # noqa: E402
from sequences.store.search import CaseIndex  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=150_000)
    ap.add_argument("--decisions", type=int, default=300)
    ap.add_argument("--offline", type=int, default=1000, help="test cases for the offline rate")
    args = ap.parse_args()
    t0 = time.perf_counter()
    cb = build(args.cases)
    index = CaseIndex(cb)
    built = time.perf_counter() - t0
    rng = np.random.default_rng(7)
    picks = rng.choice(len(index), size=max(args.decisions, args.offline), replace=False)
    stimuli = [(jitter(index.cases[int(i)].scene, rng), index.teams[int(i)], index.cases[int(i)]) for i in picks]
    results = {"cases": len(index), "build_s": round(built, 1), "decision_ms": {}}
    for k in (1, 5):
        imitator = Imitator(index, threshold=0.8, k=k)
        times = []
        for scene, team, _case in stimuli[: args.decisions]:
            s = time.perf_counter()
            imitator.decide(scene, team)
            times.append(1000.0 * (time.perf_counter() - s))
        times.sort()
        results["decision_ms"][f"k{k}"] = {
            "median": round(statistics.median(times), 3),
            "p99": round(times[int(0.99 * (len(times) - 1))], 3),
            "max": round(times[-1], 3),
        }
    import attrs

    test = [(attrs.evolve(case, scene=scene), team) for scene, team, case in stimuli[: args.offline]]
    report = offline_evaluation(Imitator(index, threshold=0.8), test)
    per_case = 1000.0 * report.seconds / len(test)
    results["offline"] = {
        "test_cases": len(test),
        "seconds": round(report.seconds, 2),
        "ms_per_case": round(per_case, 3),
        "seconds_for_7000": round(7000 * per_case / 1000.0, 1),
        "global_f": round(report.evaluation.global_f, 3),
        "coverage_at_0.8": round(report.coverage, 3),
    }
    for k, v in results["decision_ms"].items():
        print(f"decision, {k}: median {v['median']} ms, p99 {v['p99']} ms, max {v['max']} ms ({len(index)} cases; goal 10 ms)")
    o = results["offline"]
    print(
        f"offline: {o['ms_per_case']} ms a test case, 7,000 test cases in {o['seconds_for_7000']} s (goal 30 s); "
        f"global F {o['global_f']}, coverage at 0.8 {o['coverage_at_0.8']} on jittered cases of the base"
    )
    write_results("imitate.json", results)


if __name__ == "__main__":
    main()
