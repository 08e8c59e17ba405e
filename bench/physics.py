"""The closed loop's physics against recorded games: from each play_on cycle of a shared
trace and the command the observed player sent in it, the next cycle's sense_body (speed,
stamina, head angle, effort), localised pose and (after a kick) ball predicted by
``sequences.connecting.physics``, against the recorded next cycle; beside it the hold
baseline (the state held, moved on at the speed seen: what the open-loop run-in does).

Prints, per trace and per command, each quantity's median, 90th and 99th percentile of the
absolute error and the share within its tolerance; writes bench/results/physics.json.

    python bench/physics.py [TRACE ...]   (default: the helios-base, ORCA and Trilearn games)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fakeserver.bridge.importer import import_trace  # noqa: E402
from sequences.cases.case import CaseBase  # noqa: E402
from sequences.experiments.physics_check import check_casebase, summary  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
TRACES = ("helios_base_l_7", "orca_l_7", "trilearn_l_7")
UNITS = {"speed": "m", "stamina": "", "head_angle": "deg", "effort": "", "position": "m", "body": "deg", "ball": "m"}


def _cell(row: dict) -> str:
    if not row["pairs"]:
        return "-"
    return f"{row['median']:.3f} / {row['p90']:.3f} / {row['p99']:.3f} ({row['within']:.3f})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("traces", nargs="*", default=list(TRACES))
    args = ap.parse_args()
    out = {}
    for name in args.traces:
        path = Path(name) if Path(name).exists() else DATA / f"{name}.jsonl.gz"
        episode, _ = import_trace(path)
        started = time.perf_counter()
        errors = check_casebase(CaseBase((episode,)))
        took = time.perf_counter() - started
        out[path.name] = {"pairs": int(len(errors.action)), "seconds": took}
        print(f"\n{path.name}: {len(errors.action)} pairs of play_on cycles, checked in {took:.2f} s")
        print("  median / p90 / p99 of |predicted - recorded| (share within tolerance); physics | hold")
        for actions in (None, ("dash",), ("turn",), ("kick",)):
            s = summary(errors, actions)
            label = "every command" if actions is None else actions[0]
            out[path.name][label] = s
            print(f"  {label}:")
            for q, row in s.items():
                if row["physics"]["pairs"]:
                    print(
                        f"    {q:10s} {UNITS[q]:3s} n={row['physics']['pairs']:5d}  "
                        f"{_cell(row['physics'])} | {_cell(row['hold'])}  (tolerance {row['tolerance']})"
                    )
    results = ROOT / "bench" / "results"
    results.mkdir(exist_ok=True)
    (results / "physics.json").write_text(json.dumps(out, indent=1) + "\n")
    print(f"\nwrote {results / 'physics.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
