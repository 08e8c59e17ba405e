"""What game logs cost (issue #29): the cycle's share beside the case log's, the worker's own
time, and a campaign with and without them, side by side.

* ``caselog``: what a case record costs the loop (``bench/caselog.py``'s measure, in this run);
* ``gamelog_loop``: what the game logs cost the loop: one line a sequence on the worker's pipe
  (``GameLogFollower.sequence``), shared by the sequence's records (``--per-sequence``, 15:
  the paper's connecting sequences here);
* ``worker``: what the worker spends a record off the loop (the case log line read, the
  problem placed, its show and messages written), on the shared helios-base game;
* ``campaign``: ``fakeserver experiment connecting`` with the memory stub, synch clock, with
  game logs and with ``--no-game-logs``, alternated ``--rounds`` times: wall seconds.

    python bench/gamelog.py [--rounds 3] [--runs 2] [--per-run 40]

Prints medians and writes bench/results/gamelog.json.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from results_file import write_results  # noqa: E402

from fakeserver.bridge.importer import import_any  # noqa: E402
from fakeserver.core.monitor import monitor_params  # noqa: E402
from fakeserver.core.options import parse_rcss_options  # noqa: E402
from fakeserver.daemon.gamelogs import GameLogFollower, Teams, follow  # noqa: E402
from sequences.cases.case import CaseBase, write_casebase  # noqa: E402
from sequences.cases.caselog import CaseLogWriter, CaseRecord, ClientRef  # noqa: E402
from sequences.cases.problem import Action  # noqa: E402
from sequences.connecting.build import case_problem  # noqa: E402

TRACE = ROOT.parent / "shared" / "data" / "helios_base_l_7.jsonl.gz"


def _caselog_us() -> float:
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "caselog.py"), "--records", "2000"],
                         capture_output=True, text=True, check=True)  # fmt: skip
    data = json.loads((ROOT / "bench" / "results" / "caselog.json").read_text())
    print(out.stdout.splitlines()[0])
    return data["us"]["per_record"]


def _loop_us(per_sequence: int, tmp: Path) -> float:
    """The pipe write a sequence start costs, shared by its records (the worker running)."""
    log = tmp / "loop.jsonl"
    log.write_text("")
    f = GameLogFollower(log, tmp / "loop-games", monitor_params(parse_rcss_options([])))
    f.start()
    times = []
    for n in range(2000):
        t0 = time.perf_counter()
        f.sequence(f"connecting/with/run-0/pick-{n}", "HELIOS_base")
        times.append(time.perf_counter() - t0)
        if n % 100 == 0:
            time.sleep(0.01)  # as sequences come: the worker reads its pipe meanwhile
    f.close()
    return 1e6 * statistics.median(times) / per_sequence


def _worker_us(tmp: Path, records: int) -> float:
    """The worker's time a record: a case log of the helios-base game, followed to its end."""
    cb, _ = import_any([str(TRACE)])
    e = cb.episodes[0]
    log = tmp / "worker.jsonl"
    w = CaseLogWriter(log)
    cases = list(e.cases)[:records]
    for i, c in enumerate(cases):
        w.write_case(CaseRecord("stretch", 1, i, "target", i + 1, c.time, ClientRef("HELIOS_base", 7, "l", 19),
                                case_problem(c), c.action, answer=Action(c.action.name, c.action.args)))  # fmt: skip
    w.close()
    params = monitor_params(parse_rcss_options([]))
    teams = Teams(io.StringIO('{"sequence": "stretch", "team": "HELIOS_base"}\n'))
    teams.done.wait(5)  # its stream closed at once: the case log is followed to its end
    (tmp / "worker-games").mkdir()
    t0 = time.perf_counter()
    n = follow(log, tmp / "worker-games", params, 6, teams, os.getppid())
    return 1e6 * (time.perf_counter() - t0) / n


def _campaign_s(tmp: Path, cb: Path, game_logs: bool, k: int, runs: int, per_run: int) -> float:
    out = tmp / f"camp-{'on' if game_logs else 'off'}-{k}"
    argv = [sys.executable, "-m", "fakeserver", "experiment", "connecting", "--case-base", str(cb),
            "--expert", "stub-memory", "--runs", str(runs), "--per-run", str(per_run), "--seed", "0",
            "-o", str(out), *([] if game_logs else ["--no-game-logs"])]  # fmt: skip
    t0 = time.perf_counter()
    subprocess.run(argv, capture_output=True, text=True, check=True, timeout=1800)
    took = time.perf_counter() - t0
    assert any((out / "game-logs").rglob("*.rcg")) == game_logs
    return took


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--per-run", type=int, default=40)
    ap.add_argument("--per-sequence", type=int, default=15)
    ap.add_argument("--records", type=int, default=3858)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        case_us = _caselog_us()
        loop_us = _loop_us(args.per_sequence, tmp)
        worker_us = _worker_us(tmp, args.records)
        from expert_adapters.simulation import observed_case_base

        cb = tmp / "cb.jsonl"
        write_casebase(cb, CaseBase(observed_case_base("memory", episodes=2, cycles=600, seed=0).episodes))
        on, off = [], []
        for k in range(args.rounds):  # alternated: the machine's load moves
            on.append(_campaign_s(tmp, cb, True, k, args.runs, args.per_run))
            off.append(_campaign_s(tmp, cb, False, k, args.runs, args.per_run))
    med_on, med_off = statistics.median(on), statistics.median(off)
    out = {
        "caselog_us_per_record": case_us,
        "gamelog_loop_us_per_record": round(loop_us, 3),
        "share_of_caselog": round(loop_us / case_us, 4),
        "worker_us_per_record": round(worker_us, 1),
        "campaign_s": {"with": [round(x, 2) for x in on], "without": [round(x, 2) for x in off]},
        "campaign_median_ratio": round(med_on / med_off, 3),
    }
    print(f"case log: {case_us} us a record in the loop; game logs: {loop_us:.3f} us a record in the "
          f"loop ({100 * loop_us / case_us:.2f}% of the case log's); the worker: {worker_us:.0f} us a "
          f"record off the loop")  # fmt: skip
    print(f"campaign (connecting {args.runs} x {args.per_run}, memory stub, synch): with game logs "
          f"{med_on:.2f} s, without {med_off:.2f} s (medians of {args.rounds}, alternated): "
          f"{med_on / med_off:.3f}x")  # fmt: skip
    write_results("gamelog.json", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
