"""Codec throughput on the recorded datagrams: see and sense_body, parse and format.

Prints messages per second (median of several rounds, each over every recorded see and
sense_body of the transcripts and the helios-base trace) and writes bench/results/codec.json.

    python bench/codec.py [--rounds 7]
"""

from __future__ import annotations

import argparse
import gzip
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fakeserver.protocol import (  # noqa: E402
    format_see,
    format_sense_body,
    parse_see,
    parse_sense_body,
    unframe,
)

SHARED = ROOT.parent / "shared"


def load_messages() -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
    sys.path.insert(0, str(ROOT / "tests"))
    from transcripts import datagrams  # the tests' own reader: per-client versions

    sees, bodies = [], []
    for path in sorted((SHARED / "protocol" / "transcripts").glob("*.jsonl")):
        for d in datagrams(path):
            if d.dir != "recv":
                continue
            text = unframe(d.raw, d.compressed)
            if text.startswith("(see "):
                sees.append((text, d.version))
            elif text.startswith("(sense_body "):
                bodies.append((text, d.version))
    with gzip.open(SHARED / "data" / "helios_base_l_7.jsonl.gz", "rt") as fh:
        for line in fh:
            rec = json.loads(line)
            if rec["dir"] == "s2c":
                if rec["raw"].startswith("(see "):
                    sees.append((rec["raw"], 18))
                elif rec["raw"].startswith("(sense_body "):
                    bodies.append((rec["raw"], 18))
    return sees, bodies


def rate(fn, items, rounds: int) -> float:
    per_round = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for item in items:
            fn(item)
        per_round.append(len(items) / (time.perf_counter() - t0))
    return statistics.median(per_round)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    sees, bodies = load_messages()
    see_events = [(parse_see(t), v) for t, v in sees]
    body_events = [(parse_sense_body(t), v) for t, v in bodies]
    objects = statistics.mean(len(e.rows) for e, _ in see_events)
    # the "typical see": about 30 objects
    typical = [(t, v) for t, v in sees if 25 <= len(parse_see(t).rows) <= 35]
    typical_events = [(parse_see(t), v) for t, v in typical]
    results = {
        "see_messages": len(sees),
        "see_objects_mean": round(objects, 1),
        "sense_body_messages": len(bodies),
        "see_parse_per_s": rate(lambda tv: parse_see(tv[0]), sees, args.rounds),
        "see_format_per_s": rate(lambda ev: format_see(ev[0], ev[1]), see_events, args.rounds),
        "typical_see_messages": len(typical),
        "typical_see_parse_per_s": rate(lambda tv: parse_see(tv[0]), typical, args.rounds),
        "typical_see_format_per_s": rate(
            lambda ev: format_see(ev[0], ev[1]), typical_events, args.rounds
        ),
        "sense_body_parse_per_s": rate(lambda tv: parse_sense_body(tv[0]), bodies, args.rounds),
        "sense_body_format_per_s": rate(
            lambda ev: format_sense_body(ev[0], ev[1]), body_events, args.rounds
        ),
    }
    # byte-exactness on the same data, so the figures are for a codec that is right
    mismatches = sum(format_see(e, v) != t for (e, v), (t, _) in zip(see_events, sees, strict=True))
    mismatches += sum(
        format_sense_body(e, v) != t for (e, v), (t, _) in zip(body_events, bodies, strict=True)
    )
    results["mismatches"] = mismatches
    for key, value in results.items():
        print(f"{key:26s} {value:,.0f}" if isinstance(value, float) else f"{key:26s} {value}")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "codec.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
