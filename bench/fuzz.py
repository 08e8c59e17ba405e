"""A running daemon under a million hostile datagrams (``tests/test_fuzz.py`` runs 6,000).

    python bench/fuzz.py [--datagrams 1000000] [--rate 10000] [--seed 0]

The daemon in real time (20 ms cycles), a well-behaved agent answering a sequence that lasts
the whole run, and hostile clients (``expert_adapters/fuzz.py``) sending half of the
datagrams to the init port and half from an initialised client to its dedicated port, all on
loopback, in one event loop. Prints whether the daemon kept serving, how many of the agent's
problems it answered in their cycle, and whether the case log stayed whole JSON lines; writes
``bench/results/fuzz.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import trio

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from helpers import fuzz_daemon  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datagrams", type=int, default=1_000_000)
    ap.add_argument("--rate", type=float, default=10_000.0, help="hostile datagrams a second")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    cycle_s = 0.02
    problems = int(args.datagrams / args.rate / cycle_s) + 100
    log = Path(tempfile.mkdtemp(prefix="fuzz-")) / "cases.jsonl"
    got = trio.run(fuzz_daemon, log, args.datagrams, args.seed, 5.0, problems, args.rate)
    actions = [c["action"]["name"] for c in got["good_cases"]]
    answered = sum(a == "dash" for a in actions)
    result = {
        "datagrams": got["sent"],
        "seconds": round(got["fuzz_seconds"], 1),
        "rate_per_s": round(got["sent"] / got["fuzz_seconds"]),
        "daemon_alive": got["alive"],
        "hostile_inits": got["hostile_inits"],
        "agent_problems": problems,
        "agent_presented": got["good_feed"]["presented"],
        "agent_answered_in_cycle": answered,
        "case_log_lines": got["lines"],
        "case_log_bad_lines": got["bad_lines"],
        "case_log_longest_line": got["longest_line"],
    }
    for k, v in result.items():
        print(f"{k:28s} {v}")
    out = ROOT / "bench" / "results" / "fuzz.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    return 0 if got["alive"] and got["bad_lines"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
