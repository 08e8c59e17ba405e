"""Resident memory of the daemon, every process of it together (the daemon and its compiling
workers), against problems queued (the goal: 150,000 problems queued in under 300 MB with 22
clients presenting), and how long feeding them took (the goal: under 15 s).

    python bench/memory.py [--problems 150000] [--limit-mb 4000] [--clients 22]

Starts ``fakeserver serve --clock synch``, with ``--clients`` players of ``bench/agent.c``
connected (22 by default; 0: none, so every feed stays queued) answering each (think) at
once, makes
one long sequence from a shared trace (helios-base 7, the whole game: 3,718 problems with
their sees, as a campaign's sequences are), feeds it again and again over the control
socket, and reads the daemon's VmRSS from /proc after each feed: a line from 0 to
``--problems`` fed (with clients, the feeds run as they come: the problems still queued, fed
less presented, are printed beside). Stops early at ``--limit-mb`` to spare the machine. Prints the table and the
KB a problem, writes ``bench/results/memory.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fakeserver.commands.processes import Daemon  # noqa: E402

TRACE = ROOT.parent / "shared" / "data" / "helios_base_l_7.jsonl.gz"


def _rss_of(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d.name))
            except (OSError, ValueError, IndexError):
                pass
    return out


def rss_by_process(pid: int) -> dict[int, float]:
    """The resident memory (MB) of the daemon and of every process under it (its compiling
    workers and their resource tracker), by pid."""
    todo, out = [pid], {}
    while todo:
        p = todo.pop()
        out[p] = _rss_of(p)
        todo += _children(p)
    return out


def rss_mb(pid: int) -> float:
    """The resident memory of the daemon and every process under it, in MB."""
    return sum(rss_by_process(pid).values())


def fakeserver(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "fakeserver", *args], check=True, capture_output=True, cwd=ROOT)


def main(argv=None) -> int:

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=150_000)
    ap.add_argument("--limit-mb", type=float, default=4000.0)
    ap.add_argument("--trace", default=str(TRACE))
    ap.add_argument("--clients", type=int, default=22, help="bench/agent.c players connected")
    ap.add_argument("--daemon-args", default="", help="more of the daemon's options, one string")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cb, seq = Path(tmp) / "cb.jsonl", Path(tmp) / "game.jsonl"
        fakeserver("import", args.trace, "-o", str(cb))
        episode = Path(args.trace).name.split(".")[0]
        fakeserver("sequence", "--case-base", str(cb), "--episode", episode, "--timing", "recorded", "-o", str(seq))
        per_feed = sum(1 for _ in seq.open()) - 1
        daemon = Daemon(
            ["--clock", "synch", "--case-log", str(Path(tmp) / "cases.jsonl"), "--log-format", "json",
             *args.daemon_args.split()],
            cwd=ROOT,
        )  # fmt: skip
        server, port = daemon.process, daemon.port
        rows = []
        agents = None
        try:
            client = daemon.client(timeout=600)
            if args.clients:
                sys.path.insert(0, str(ROOT / "bench"))
                from daemon import agent_command

                agents = subprocess.Popen(
                    [*agent_command("c"), str(port), str(args.clients), "synch", "3600"],
                    stdout=subprocess.PIPE, text=True,
                )
                if agents.stdout.readline().strip() != "ready":
                    raise SystemExit("the agents did not connect")
            time.sleep(0.5)
            rows.append({"problems": 0, "queued": 0, "rss_mb": round(rss_mb(server.pid), 1), "feed_s": 0.0})
            queued = 0
            with client:
                if args.clients:
                    # paused while they are fed: all of them stay queued, the clients waiting
                    client.request({"op": "pause"})
                while queued < args.problems:  # whole feeds, up to at least --problems
                    t0 = time.monotonic()
                    reply = client.request({"op": "feed", "path": str(seq)})
                    if not reply.get("ok"):
                        raise SystemExit(f"feed failed: {reply}")
                    queued += per_feed
                    rss = rss_mb(server.pid)
                    presented = client.request({"op": "status", "feeds": "counts"}).get("presented", 0)
                    rows.append({"problems": queued, "queued": queued - presented, "rss_mb": round(rss, 1), "feed_s": round(time.monotonic() - t0, 2)})
                    print(f"{queued:>8} problems fed, {queued - presented:>8} not yet presented: {rss:8.1f} MB resident ({rows[-1]['feed_s']} s to feed)", flush=True)
                    if rss > args.limit_mb:
                        print(f"stopped at {args.limit_mb:.0f} MB")
                        break
                if args.clients:
                    # then presented to the clients for a while: every client's feed running,
                    # its window of problems prepared, the rest still queued
                    client.request({"op": "resume"})
                    for _ in range(5):
                        time.sleep(2.0)
                        presented = client.request({"op": "status", "feeds": "counts"}).get("presented", 0)
                        rss = rss_mb(server.pid)
                        rows.append({"problems": queued, "queued": queued - presented, "rss_mb": round(rss, 1),
                                     "feed_s": 0.0, "presenting": True})
                        print(f"presenting: {presented:>8} presented, {queued - presented:>8} still queued: "
                              f"{rss:8.1f} MB resident", flush=True)
            parts = rss_by_process(server.pid)
            print("by process (MB): " + ", ".join(
                f"{'daemon' if p == server.pid else p} {v:.1f}" for p, v in parts.items()))
        finally:
            if agents is not None:
                agents.kill()
                agents.wait(timeout=10)
            daemon.stop(grace=60)
    base = rows[0]["rss_mb"]
    last = max(rows, key=lambda r: r["rss_mb"])
    per_problem_kb = (last["rss_mb"] - base) * 1024.0 / max(1, last["problems"])
    print(f"idle {base} MB, at most {last['rss_mb']} MB with {last['problems']} fed ({args.clients} clients): "
          f"{per_problem_kb:.1f} KB resident a problem (goal: under 300 MB at 150,000)")
    out = ROOT / "bench" / "results" / "memory.json"
    out.parent.mkdir(exist_ok=True)
    feed_s = sum(r["feed_s"] for r in rows)
    print(f"fed in {feed_s:.1f} s in all (the goal: 150,000 problems fed in under 15 s)")
    out.write_text(json.dumps({"per_feed": per_feed, "clients": args.clients, "feed_s": round(feed_s, 2),
                               "daemon_args": args.daemon_args, "rows": rows, "kb_per_problem": round(per_problem_kb, 2)}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
