"""Connectors on scene pairs drawn from the shared traces: the vectorised implementation
against the plain per-object reference of the tests, side by side in one run.

Prints connecting problems per second for the vectorised ``connect_many`` on a scene table
(built once, as a case base or a file of problems is: its cost per problem is reported
apart), for the same with the table built inside the timing, for ``connectors`` called pair
by pair, and for the reference; their ratios; the cost of materialising Problem values for
a file; and whether all agree on every pair. Writes bench/results/connectors.json.

The allocator is set as fakeserver's command line sets it (``fakeserver.alloc``: freed memory
kept for reuse), unless ``--default-allocator``.

    python bench/connectors.py [--pairs 300] [--alpha 0.05]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from reference_connectors import reference_connectors  # noqa: E402

from fakeserver.bridge.importer import import_trace  # noqa: E402
from fakeserver.commands.alloc import keep_freed_memory  # noqa: E402
from sequences.cases.problem import Problem  # noqa: E402
from sequences.cases.scene import Scene  # noqa: E402
from sequences.connecting.connectors import SceneTable, connect_many, connectors  # noqa: E402

DATA = ROOT.parent / "shared" / "data"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=300)
    ap.add_argument("--alpha", type=float, default=0.05)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument(
        "--default-allocator",
        action="store_true",
        help="leave glibc's allocator as it is (fakeserver's command line keeps freed memory)",
    )
    args = ap.parse_args()
    tuned = False if args.default_allocator else keep_freed_memory()
    pools = []
    for name, team in (
        ("turn_last_seen_ball_carleton_1.lsf.gz", "Carleton"),
        ("helios_base_l_7.lsf.gz", "HELIOS_base"),
    ):
        ep, _ = import_trace(DATA / name)
        pools.append(([c for c in ep.cases if c.scene.objects], team))
    rng = np.random.default_rng(0)
    pairs = []
    for _ in range(args.pairs):
        cases, team = pools[int(rng.integers(len(pools)))]
        a, b = (cases[int(i)] for i in rng.integers(len(cases), size=2))
        # the reference walks the seen objects; give both the same body sense
        pairs.append(
            (Problem(a.scene, a.time), Problem(Scene(b.scene.objects, a.scene.body), b.time), team)
        )

    problems = [p for ps, pe, _t in pairs for p in (ps, pe)]
    index = np.arange(len(problems)).reshape(-1, 2)
    teams = [t for _ps, _pe, t in pairs]

    def run_table():
        return SceneTable.of(problems)

    def run_batch(table):
        return connect_many(table, index, args.alpha, team=teams)

    def run_single():
        return [connectors(ps, pe, args.alpha, team=t) for ps, pe, t in pairs]

    def run_ref():
        return [reference_connectors(ps, pe, args.alpha, team=t) for ps, pe, t in pairs]

    times: dict[str, list[float]] = {k: [] for k in ("table", "batch", "single", "ref", "mat")}
    for _ in range(args.rounds):
        s = time.perf_counter()
        table = run_table()
        times["table"].append(time.perf_counter() - s)
        s = time.perf_counter()
        fast = run_batch(table)
        times["batch"].append(time.perf_counter() - s)
        s = time.perf_counter()
        single = run_single()
        times["single"].append(time.perf_counter() - s)
        s = time.perf_counter()
        ref = run_ref()
        times["ref"].append(time.perf_counter() - s)
        s = time.perf_counter()
        for c in fast:
            c.problems()
        times["mat"].append(time.perf_counter() - s)
    steps = sum(len(c) for c in fast)
    agree = 0
    for c, r in zip(fast, ref, strict=True):
        same = len(c) == len(r)
        for k in range(min(len(c), len(r))):
            mine = sorted(
                (c.objects[m].name, tuple(np.round(np.nan_to_num(c.values[k, m], nan=-999), 6)))
                for m in np.flatnonzero(c.present[k])
            )
            theirs = sorted(
                (o.name, tuple(np.round(np.nan_to_num(np.array(v), nan=-999), 6))) for o, v in r[k]
            )
            same = same and mine == theirs
        agree += same
    for c, c1 in zip(fast, single, strict=True):
        assert np.array_equal(c.present, c1.present) and np.array_equal(
            np.nan_to_num(c.values, nan=-999), np.nan_to_num(c1.values, nan=-999)
        )
    med = {k: statistics.median(v) for k, v in times.items()}
    results = {
        "pairs": len(pairs),
        "alpha": args.alpha,
        "connecting_problems": steps,
        "mean_length": round(steps / len(pairs), 1),
        "batch_on_table_per_s": round(steps / med["batch"]),
        "batch_with_table_per_s": round(steps / (med["batch"] + med["table"])),
        "pair_by_pair_per_s": round(steps / med["single"]),
        "reference_per_s": round(steps / med["ref"]),
        "speedup_batch": round(med["ref"] / med["batch"], 1),
        "speedup_batch_with_table": round(med["ref"] / (med["batch"] + med["table"]), 1),
        "speedup_pair_by_pair": round(med["ref"] / med["single"], 1),
        "table_us_per_problem": round(med["table"] / len(problems) * 1e6, 1),
        "problem_values_per_s": round(steps / med["mat"]),
        "agree": f"{agree}/{len(pairs)}",
        "allocator": "keeps freed memory, as the CLI" if tuned else "glibc default",
    }
    for k, v in results.items():
        print(f"{k:28s} {v}")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "connectors.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
