"""The connecting experiment at the paper's full scale, timed: 25 runs x 100 sequences, with
and without connecting problems (about 100,000 problems), N memory stubs in one daemon on
the synch clock.

    python bench/experiment.py [--players 11 1] [--runs 25] [--per-run 100] [--case-base CB]
    python bench/experiment.py --clock realtime --time-scale 5 --players 4 1 --runs 1 --per-run 20

The case base is the memory stub observed in two simulated games (what ``fakeserver demo``
uses), unless ``--case-base`` names another. Each player count is a whole campaign, one
after the other in this run, so their figures compare side by side. Prints, per count: the
design's, the presentation's and the scoring and report's seconds, problems per second and
daemon cycles per second (a synch cycle with N experts serves up to N problems); goal: the
whole under 300 s with 11 stubs on a 2-core machine. On the synch clock the stubs and the
daemon share the CPUs, so more stubs serve more problems per cycle but not per second; on the
real-time clock (as slow real experts run) N experts finish N times sooner: the second form
measures that. Writes bench/results/experiment.json (experiment-realtime.json).
Loopback only; every presentation is bounded by --timeout.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--players", type=int, nargs="+", default=[11, 1])
    ap.add_argument("--runs", type=int, default=25)
    ap.add_argument("--per-run", type=int, default=100)
    ap.add_argument("--case-base", default=None)
    ap.add_argument("--clock", choices=["synch", "realtime"], default="synch")
    ap.add_argument(
        "--time-scale", type=float, default=1.0, help="realtime this much faster (5: 20 ms cycles)"
    )
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--keep", default=None, help="leave the campaigns in this folder")
    args = ap.parse_args()

    from expert_adapters.simulation import observed_case_base
    from fakeserver.commands.common import load_casebase
    from fakeserver.commands.engine import ExpertSettings
    from fakeserver.commands.experiment import run_campaign
    from sequences.cases.case import write_casebase

    work = Path(args.keep or tempfile.mkdtemp(prefix="bench-experiment-"))
    work.mkdir(parents=True, exist_ok=True)
    if args.case_base:
        cb_path = Path(args.case_base)
        cb = load_casebase(cb_path)
    else:
        cb = observed_case_base("memory", 2, 600, 0)
        cb_path = work / "casebase.jsonl"
        write_casebase(cb_path, cb)
    results = []
    for players in args.players:
        design = {
            "experiment": "connecting",
            "seed": 0,
            "case_base": str(cb_path.resolve()),
            "runs": args.runs,
            "per_run": args.per_run,
            "alpha": 0.05,
            "window": 20,
            "remove": [1, 10],
            "score": "last",
            "mode": "absolute",
        }
        expert = ExpertSettings(
            "stub-memory", players=players, team="Stub", clock=args.clock,
            time_scale=args.time_scale, timeout=args.timeout,
        )
        folder = work / f"connecting-{players}"
        shutil.rmtree(folder, ignore_errors=True)
        t0 = time.monotonic()
        data = run_campaign(design, cb, folder, expert, progress=False, out=io.StringIO())
        total = time.monotonic() - t0
        p = data["presentation"]
        row = {
            "players": players,
            "problems": p["problems"],
            "sequences": p["sequences"],
            "seconds_total": round(total, 2),
            "seconds_presenting": round(p["seconds"], 2),
            "seconds_design_score_report": round(total - p["seconds"], 2),
            "problems_per_s": round(p["problems"] / p["seconds"], 1),
            "cycles": p["cycles"],
            "cycles_per_s": round(p["cycles"] / p["seconds"], 1),
            "f_with": round(data["scores"]["connecting/with"]["paper_f"]["mean"], 4),
            "f_without": round(data["scores"]["connecting/without"]["paper_f"]["mean"], 4),
            "goal_s": 300,
        }
        results.append(row)
        print(
            f"{players:2d} stubs: {row['problems']:,} problems in {row['sequences']:,} sequences; "
            f"{total:.1f} s in all ({row['seconds_presenting']:.1f} s presenting, "
            f"{row['seconds_design_score_report']:.1f} s design, scoring and report); "
            f"{row['problems_per_s']:,.0f} problems/s, {row['cycles_per_s']:,.0f} cycles/s; "
            f"F with {row['f_with']:.3f}, without {row['f_without']:.3f}",
            flush=True,
        )
    if len(results) > 1:
        a, b = results[0], results[-1]
        print(
            f"{a['players']} stubs against {b['players']}: {b['seconds_presenting'] / a['seconds_presenting']:.2f}x as fast presenting"
        )
    name = "experiment.json" if args.clock == "synch" else f"experiment-{args.clock}.json"
    out = ROOT / "bench" / "results" / name
    out.write_text(
        json.dumps(
            {
                "machine_cpus": os.cpu_count(),
                "runs": args.runs,
                "per_run": args.per_run,
                "clock": args.clock,
                "time_scale": args.time_scale,
                "results": results,
            },
            indent=1,
        )
        + "\n"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
