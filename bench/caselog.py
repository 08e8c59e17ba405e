"""What a case record costs the daemon: bytes and microseconds per record (issue #12).

A record stays self-contained (S, A, T): the problem as its sequence-file JSON (made once per
problem when the feed is prepared, or in the cycle before it for a feed held as lines), the
expert's datagrams as received, the action, the known answer. Measured on the shared
helios-base game presented as one sequence, with a one-command answer per cycle:

* ``line``: the closed cycle's log line as the daemon makes it (``ServerCore.record_lines``:
  the problem's JSON and its known answer spliced in as the text the feed holds);
* ``write``: appended and flushed (``CaseLogWriter``), the fsync left to the writer's thread;
* ``problem_json``: serialising the problem, which ``line`` does not do again per record.

    python bench/caselog.py [--records 3000]

Prints medians (us a record) and bytes a record, writes bench/results/caselog.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from results_file import write_results  # noqa: E402

from fakeserver.bridge.importer import import_any  # noqa: E402
from fakeserver.core.servercore import Opened, PendingCase, ServerCore  # noqa: E402
from fakeserver.protocol import ClientConnection, Init  # noqa: E402
from sequences.cases.case import CaseBase  # noqa: E402
from sequences.cases.caselog import CaseLogWriter  # noqa: E402
from sequences.cases.seqfile import problem_to_json  # noqa: E402
from sequences.connecting.build import episode_stretch  # noqa: E402

TRACE = ROOT.parent / "shared" / "data" / "helios_base_l_7.jsonl.gz"
ADDR = ("127.0.0.1", 40001)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=3000)
    args = ap.parse_args()
    cb, _ = import_any([str(TRACE)])
    e = cb.episodes[0]
    seq = episode_stretch(CaseBase((e,)), e.id, e.cases[0].time, e.cases[-1].time)
    core = ServerCore()
    got = core.receive_init_port(ADDR, ClientConnection(19).send(Init("T", 19.0)))
    cid = next(o.client for o in got.outputs if isinstance(o, Opened))
    feed = core.new_feed(seq, "bench", None)
    feed.prepare({19})
    core.enqueue([feed])
    pending = []
    n = min(args.records, len(seq))
    for k in range(n + 1):
        pending += [r for r in core.begin_cycle(k).records if type(r) is PendingCase]
        core.receive_dedicated(cid, ADDR, b"(dash 80)\0")
    line, write, pj, sizes = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        writer = CaseLogWriter(Path(tmp) / "cases.jsonl")
        for p in pending:
            t0 = time.perf_counter()
            ((kind, text),) = core.record_lines([p])
            t1 = time.perf_counter()
            writer.write_line(text, kind)
            writer.flush()
            t2 = time.perf_counter()
            json.dumps(problem_to_json(core.case_record(p).problem, p.step), separators=(",", ":"))
            t3 = time.perf_counter()
            line.append(t1 - t0)
            write.append(t2 - t1)
            pj.append(t3 - t2)
            sizes.append(len(text) + 1)
        writer.sync(wait=False)
        writer.close()

    def us(xs):
        return round(1e6 * statistics.median(xs), 1)

    out = {
        "records": len(pending),
        "bytes_median": int(statistics.median(sizes)),
        "bytes_mean": round(statistics.fmean(sizes)),
        "us": {"line": us(line), "write": us(write), "problem_json": us(pj)},
    }
    out["us"]["per_record"] = round(out["us"]["line"] + out["us"]["write"], 1)
    print(
        f"{out['records']} records: {out['bytes_median']} bytes a record (median; mean {out['bytes_mean']}); "
        f"line {out['us']['line']} us, write {out['us']['write']} us: "
        f"{out['us']['per_record']} us a record in the loop (serialising the problem again would add "
        f"{out['us']['problem_json']} us)"
    )
    write_results("caselog.json", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
