"""Nearest-case search at the paper's scale: 150,000 cases (about 25 games).

The shared traces hold ~11,000 cases (the Carleton Krislet game, the small Krislet trace and
the helios-base game); the case base is made of them and of copies with every seen object's
distance and direction jittered (distance x (1 + N(0, 3%)), direction + N(0, 2 deg)), so that
no two cases are the same. Queries are cases of the base, perturbed the same way, with the
case itself excluded. Prints ms per query (median) for the indexed search and for brute force,
and how often the two agree on the top-1 similarity; writes bench/results/search.json.

    python bench/search.py [--cases 150000] [--queries 200] [--brute 100]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import attrs
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fakeserver.bridge.importer import import_trace  # noqa: E402
from sequences.cases.case import CaseBase  # noqa: E402
from sequences.store.search import CaseIndex  # noqa: E402

DATA = ROOT.parent / "shared" / "data"


def jitter(scene, rng):
    if scene.objects is None:
        return scene
    objs = tuple(
        attrs.evolve(
            o,
            dist=None if o.dist is None else round(o.dist * (1 + rng.normal(0, 0.03)), 1),
            dir=float(round(o.dir + rng.normal(0, 2.0))),
        )
        for o in scene.objects
    )
    return attrs.evolve(scene, objects=objs)


def build(n: int, seed: int = 0) -> CaseBase:
    rng = np.random.default_rng(seed)
    base = [
        import_trace(DATA / f)[0]
        for f in (
            "turn_last_seen_ball_carleton_1.lsf.gz",
            "krislet_small_1.lsf",
            "helios_base_l_7.lsf.gz",
        )
    ]
    episodes = list(base)
    total = sum(len(e.cases) for e in base)
    copy = 0
    while total < n:
        copy += 1
        for e in base:
            if total >= n:
                break
            take = e.cases[: n - total]
            eid = f"{e.id}~{copy}"
            cases = tuple(attrs.evolve(c, scene=jitter(c.scene, rng), episode=eid) for c in take)
            episodes.append(attrs.evolve(e, id=eid, cases=cases))
            total += len(cases)
    return CaseBase(tuple(episodes))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=150_000)
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--brute", type=int, default=100, help="queries also run by brute force")
    ap.add_argument("--candidates", type=int, default=512)
    args = ap.parse_args()
    t0 = time.perf_counter()
    cb = build(args.cases)
    t1 = time.perf_counter()
    index = CaseIndex(cb)
    t2 = time.perf_counter()
    rng = np.random.default_rng(1)
    picks = rng.choice(len(index), size=args.queries, replace=False)
    queries = []
    for i in picks:
        i = int(i)
        queries.append((i, jitter(index.cases[i].scene, rng), index.teams[i]))
    # all indexed queries first, then the brute-force references (a brute-force pass sweeps
    # every array and would leave the next query to a cold cache)
    fast, got_sims = [], []
    for i, scene, team in queries:
        s = time.perf_counter()
        got = index.nearest(scene, team, exclude={i}, candidates=args.candidates)
        fast.append(time.perf_counter() - s)
        got_sims.append(got[0].similarity)
    brute, agree, checked = [], 0, 0
    for n, (i, scene, team) in enumerate(queries[: args.brute]):
        s = time.perf_counter()
        ref = index.brute_force(scene, team, exclude={i})
        brute.append(time.perf_counter() - s)
        checked += 1
        agree += abs(got_sims[n] - ref[0].similarity) < 1e-9
    results = {
        "cases": len(index),
        "build_s": round(t1 - t0, 1),
        "index_s": round(t2 - t1, 1),
        "queries": len(fast),
        "query_ms_median": round(statistics.median(fast) * 1000, 3),
        "query_ms_p90": round(sorted(fast)[int(0.9 * (len(fast) - 1))] * 1000, 3),
        "brute_ms_median": round(statistics.median(brute) * 1000, 1) if brute else None,
        "speedup_median": round(statistics.median(brute) / statistics.median(fast), 1)
        if brute
        else None,
        "top1_agreement": f"{agree}/{checked}",
        "top1_agreement_pct": round(100.0 * agree / checked, 2) if checked else None,
        "candidates": args.candidates,
    }
    for k, v in results.items():
        print(f"{k:22s} {v}")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "search.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
