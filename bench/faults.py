"""A full disk for real: the daemon and a campaign on a small tmpfs (issue #31).

    python bench/faults.py [--size-kb 200] [--problems 301]

Needs root to mount a tmpfs (it says so and exits 0 where it cannot mount). Two runs:

1. **The daemon.** ``fakeserver serve --clock synch`` writes its case log on a tmpfs of
   ``--size-kb``; a reactive stub agent is presented a ``--problems`` stretch of the shared
   helios-base game. The file system fills mid-sequence: the script waits until ``status``
   says the case log is held, checks the stub is still connected and the clock stands, then
   frees space (the tmpfs is remounted larger) and waits for the sequence to end. It reports
   the records taken in, on file and lost, and checks every line of the log is whole.
2. **A campaign.** ``fakeserver experiment connecting`` with the reactive stub writes its
   folder on a tmpfs too small for it: it must fail with one line and a non-zero exit; the
   tmpfs is made larger and ``--resume`` must complete it with the report an uninterrupted
   campaign (on the ordinary disk) gives.

Prints what was kept and writes ``bench/results/faults.json``. Every wait is bounded.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fakeserver.commands.processes import Daemon  # noqa: E402

TRACE = ROOT.parent / "shared" / "data" / "helios_base_l_7.jsonl.gz"
FS = [sys.executable, "-m", "fakeserver"]


def mount_tmpfs(where: Path, kb: int) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={kb}k", "tmpfs", str(where)],
                       capture_output=True, text=True)
    return r.returncode == 0


def resize(where: Path, kb: int) -> None:
    subprocess.run(["mount", "-o", f"remount,size={kb}k", str(where)], check=True)


def umount(where: Path) -> None:
    subprocess.run(["umount", "-l", str(where)], capture_output=True)


def wait_for(pred, seconds: float, what: str):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        got = pred()
        if got:
            return got
        time.sleep(0.05)
    raise RuntimeError(f"timed out waiting for {what}")


def daemon_run(work: Path, mnt: Path, kb: int, problems: int) -> dict:
    cb, seq = work / "cb.jsonl", work / "stretch.jsonl"
    subprocess.run([*FS, "import", str(TRACE), "-o", str(cb)], check=True, capture_output=True)
    subprocess.run([*FS, "sequence", "--case-base", str(cb), "--episode", "helios_base_l_7",
                    "--from", "100", "--to", str(100 + problems - 1), "-o", str(seq)],
                   check=True, capture_output=True)
    log = mnt / "cases.jsonl"
    with (work / "server.log").open("wb") as server_log:
        daemon = Daemon(["--clock", "synch", "--case-log", str(log), "--log-format", "json"],
                        stderr=server_log, ready_s=20)  # fmt: skip
    port = daemon.port
    stub = None
    try:
        client = daemon.client(timeout=30)
        stub = subprocess.Popen([sys.executable, "-m", "expert_adapters.stub", "--port", str(port),
                                 "--policy", "reactive", "--max-seconds", "120"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_for(lambda: any(c["state"] != "gone" for c in client.request({"op": "status"})["clients"]),
                 20, "the stub to connect")
        reply = client.request({"op": "feed", "path": str(seq)})
        assert reply["ok"], reply
        held = wait_for(lambda: _held(client), 60, "the case log to fill the tmpfs")
        c1 = client.request({"op": "status"})["cycle"]
        time.sleep(1.0)
        st = client.request({"op": "status"})
        stood = st["cycle"] == c1
        connected = all(c["state"] != "gone" for c in st["clients"]) and stub.poll() is None
        resize(mnt, kb * 50)  # space comes back
        done = client.request({"op": "wait", "timeout": 120}, timeout=130)
        st = client.request({"op": "status"})
        client.request({"op": "shutdown"})
        client.close()
    finally:
        if stub is not None:
            stub.terminate()
        daemon.stop(grace=20)
    lines = log.read_text().splitlines()
    whole = sum(1 for x in lines if _is_json(x))
    cases = sum(1 for x in lines if '"kind":"case"' in x)
    presented = sum(1 for x in seq.read_text().splitlines()[1:] if x.strip())
    return {
        "game_times": f"100-{100 + problems - 1}",
        "problems": presented,
        "held_message": held["message"],
        "waiting_when_held": held["waiting"],
        "clock_stood_while_held": stood,
        "stub_connected_while_held": connected,
        "sequence_state": done["feeds"][0]["state"] if done.get("feeds") else None,
        "records_taken_in": st["case_log"]["records"],
        "cases_on_file": cases,
        "lines_whole": whole == len(lines),
        "lost": st["case_log"]["records"] - (len(lines) - 1),
    }


def _held(client):
    log = client.request({"op": "status"}).get("case_log") or {}
    return log if log.get("fault") else None


def _is_json(x: str) -> bool:
    try:
        json.loads(x)
        return True
    except ValueError:
        return False


def campaign_run(work: Path, mnt: Path, kb: int) -> dict:
    from expert_adapters.simulation import observed_case_base
    from sequences.cases.case import write_casebase

    cb = work / "small-cb.jsonl"
    write_casebase(cb, observed_case_base("reactive", episodes=1, cycles=200, seed=3))
    common = [*FS, "experiment", "connecting", "--case-base", str(cb), "--expert", "stub-reactive",
              "--runs", "2", "--per-run", "6", "--seed", "5"]
    whole = subprocess.run([*common, "-o", str(work / "whole")], capture_output=True, text=True)
    assert whole.returncode == 0, whole.stderr
    import shutil

    for p in mnt.iterdir():  # the daemon run's log out of the way, then the tmpfs made small
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    resize(mnt, kb)
    first = subprocess.run([*common, "-o", str(mnt / "camp")], capture_output=True, text=True)
    err = [x for x in first.stderr.splitlines() if x.strip()]
    resize(mnt, kb * 200)
    again = subprocess.run([*common, "--resume", "-o", str(mnt / "camp")], capture_output=True, text=True)
    same = again.returncode == 0 and json.loads((mnt / "camp" / "report.json").read_text())["scores"] == \
        json.loads((work / "whole" / "report.json").read_text())["scores"]
    return {
        "first_exit": first.returncode,
        "first_stderr_lines": len(err),
        "first_stderr": err[-1] if err else "",
        "resume_exit": again.returncode,
        "report_equal_to_uninterrupted": same,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size-kb", type=int, default=200)
    ap.add_argument("--problems", type=int, default=301, help="game times of the stretch")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="faults-"))
    mnt = work / "tmpfs"
    if os.geteuid() != 0 or not mount_tmpfs(mnt, args.size_kb):
        print("bench/faults.py: cannot mount a tmpfs here (needs root): skipped")
        return 0
    try:
        daemon = daemon_run(work, mnt, args.size_kb, args.problems)
        camp = campaign_run(work, mnt, 120)
    finally:
        umount(mnt)
    print("daemon, case log on a full tmpfs:")
    for k, v in daemon.items():
        print(f"  {k}: {v}")
    print("campaign folder on a full tmpfs:")
    for k, v in camp.items():
        print(f"  {k}: {v}")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "faults.json").write_text(json.dumps({"daemon": daemon, "campaign": camp}, indent=1) + "\n")
    ok = (daemon["lost"] == 0 and daemon["lines_whole"] and daemon["sequence_state"] == "done"
          and daemon["cases_on_file"] == daemon["problems"] and camp["first_exit"] != 0
          and camp["first_stderr_lines"] == 1 and camp["report_equal_to_uninterrupted"])
    print("all kept" if ok else "SOMETHING WAS LOST OR WRONG")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
