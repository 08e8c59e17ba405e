"""The daemon's speed and timing, with agents in another process over loopback UDP.

    python bench/daemon.py [--problems 12000] [--realtime-seconds 6] [--agents c,python]

Agents: ``c`` (bench/agent.c, compiled here with cc: an agent that costs next to nothing, so
the figures are the daemon's) and ``python`` (a selector loop, like the simple Python
clients the rcssserver figures below were measured with). With ``c`` the one-client synch
run and the real-time run are made twice: with agents sleeping in epoll_wait, and with
agents polling their sockets (``*_c_poll``; in real time from 3 ms before each sense_body
is due), so that the time a sleeping virtual CPU takes to wake up is not counted.

* synch mode: problems per second with 1 client and with 22, each answering every (think) at
  once with a body command and (done) (rcssserver 19 with one such client: 6,000 cycles/s
  with synch_micro_sleep=0; 22 clients: 1,361/s);
* realtime: the sense_body period seen by 22 clients, mean error against 100 ms and the p99
  jitter (|period - median|), as the clients timestamp the datagrams.

Prints the figures and writes bench/results/daemon.json. Loopback only; every loop bounded.
"""

from __future__ import annotations

import argparse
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
sys.path.insert(0, str(ROOT / "tests"))

AGENTS = r"""
import json, selectors, socket, sys, time
port, n, mode, seconds = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
sel = selectors.DefaultSelector()
socks = []
for i in range(n):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    team = "A" if i < 11 else "B"
    s.sendto(b"(init %s (version 19))\0" % team.encode(), ("127.0.0.1", port))
    s.settimeout(5)
    data, addr = s.recvfrom(65536)
    s.connect(addr)
    s.setblocking(False)
    s.send(b"(change_view narrow)\0")
    sel.register(s, selectors.EVENT_READ, i)
    socks.append(s)
print("ready", flush=True)
stamps = [[] for _ in range(n)]
thinks = 0
end = time.monotonic() + seconds
while time.monotonic() < end:
    for key, _ in sel.select(timeout=0.5):
        s = key.fileobj
        try:
            data = s.recv(65536)
        except OSError:
            continue
        if mode == "synch":
            if data.startswith(b"(think)"):
                thinks += 1
                s.send(b"(dash 50)\0")
                s.send(b"(done)\0")
        elif data.startswith(b"(sense_body"):
            stamps[key.data].append(time.monotonic())
print(json.dumps({"thinks": thinks, "stamps": stamps}), flush=True)
"""


def _feed_long_sequence(server_port_control: int, problems: int, n_clients: int) -> None:
    from fakeserver.daemon.control import ControlClient
    from sequences.seqfile import sequence_to_lines

    from helpers import numbered_sequence

    with ControlClient("127.0.0.1", server_port_control) as c:
        for i in range(n_clients):
            team = "A" if i < 11 else "B"
            unum = i % 11 + 1
            seq = numbered_sequence(problems, f"bench-{team}-{unum}")
            reply = c.request(
                {"op": "feed", "sequence": list(sequence_to_lines(seq)), "to": f"{team}:{unum}"}
            )
            assert reply["ok"], reply


def agent_command(kind: str) -> list[str]:
    """The agents' command line: ``c`` is bench/agent.c, compiled here into a temporary
    directory (the daemon, not the agent, should be what is measured), ``python`` the
    selector loop above."""
    if kind == "python":
        return [sys.executable, "-c", AGENTS]
    out = Path(tempfile.mkdtemp()) / "agent"
    subprocess.run(
        ["cc", "-O2", "-o", str(out), str(ROOT / "bench" / "agent.c")], check=True, timeout=60
    )
    return [str(out)]


def _run(
    mode: str,
    n_clients: int,
    problems: int,
    seconds: float,
    port: int,
    cport: int,
    want_status: bool = False,
    agent: list[str] | None = None,
    agent_mode: str | None = None,
) -> dict:
    fd, log = tempfile.mkstemp(suffix=".jsonl")
    os.close(fd)
    cmd = [
        sys.executable,
        "-m",
        "fakeserver",
        "serve",
        "--port",
        str(port),
        "--control-port",
        str(cport),
        "--clock",
        mode,
        "--case-log",
        log,
        "--log-level",
        "warning",
    ]
    server = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        # the UDP port is bound before the control socket answers: wait for that (a fixed
        # sleep lost the agents' inits on a slow start)
        from fakeserver.daemon.control import ControlClient as _Control

        deadline = time.monotonic() + 30
        while True:
            try:
                with _Control("127.0.0.1", cport):
                    break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        agents = subprocess.Popen(
            [
                *(agent or agent_command("python")),
                str(port),
                str(n_clients),
                agent_mode or mode,
                str(seconds),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert agents.stdout.readline().strip() == "ready"
        t_feed = time.monotonic()
        if mode == "synch":
            _feed_long_sequence(cport, problems, n_clients)
        out = json.loads(agents.stdout.readline())
        status = None
        if want_status:
            from fakeserver.daemon.control import ControlClient

            with ControlClient("127.0.0.1", cport) as c:
                status = c.request({"op": "status"})
        agents.wait(timeout=seconds + 10)
        elapsed = time.monotonic() - t_feed
    finally:
        server.terminate()
        server.wait(timeout=10)
    with Path(log).open() as fh:
        walls = [json.loads(line)["wall"] for line in fh if line.startswith('{"kind":"case"')]
    Path(log).unlink()
    # the rate between the first and the last case logged, so the feed itself is not counted
    span = (max(walls) - min(walls)) if len(walls) > 1 else elapsed
    return {"out": out, "cases": len(walls), "elapsed": span, "status": status}


def synch(
    n_clients: int,
    problems: int,
    seconds: float,
    port: int,
    cport: int,
    agent,
    agent_mode=None,
    repeat: int = 1,
) -> dict:
    """Problems per second over ``repeat`` runs (a fresh daemon each): the median, and the
    slowest and fastest run (the machines are shared: one run is one sample)."""
    rates, cases = [], 0
    for _ in range(repeat):
        r = _run(
            "synch", n_clients, problems, seconds, port, cport, agent=agent, agent_mode=agent_mode
        )
        # cases logged within the run's window, per second, over all clients
        rates.append(r["cases"] / r["elapsed"])
        cases = r["cases"]
    med = statistics.median(rates)
    return {
        "clients": n_clients,
        "cases": cases,
        "runs": repeat,
        "problems_per_s": round(med, 1),
        "slowest": round(min(rates), 1),
        "fastest": round(max(rates), 1),
        "cycles_per_s": round(med / n_clients, 1),
    }


def realtime(n_clients: int, seconds: float, port: int, cport: int, agent, agent_mode=None) -> dict:
    r = _run(
        "realtime",
        n_clients,
        0,
        seconds,
        port,
        cport,
        want_status=True,
        agent=agent,
        agent_mode=agent_mode,
    )
    periods = []
    for stamps in r["out"]["stamps"]:
        periods += [(b - a) * 1000 for a, b in zip(stamps[5:], stamps[6:], strict=False)]
    med = statistics.median(periods)
    jitter = sorted(abs(p - med) for p in periods)
    p99 = jitter[int(0.99 * (len(jitter) - 1))]
    mean = statistics.mean(periods)
    return {
        "clients": n_clients,
        "periods": len(periods),
        "mean_period_ms": round(mean, 3),
        "mean_error_pct": round((mean - 100.0) / 100.0 * 100.0, 3),
        "median_ms": round(med, 3),
        "p99_jitter_ms": round(p99, 3),
        # the daemon's own view: how late each cycle started and when its sends were done (ms)
        "server_side": r["status"]["timing_ms"] if r["status"] else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=12000)
    ap.add_argument("--synch-seconds", type=float, default=7.0)
    ap.add_argument("--realtime-seconds", type=float, default=6.0)
    ap.add_argument("--port", type=int, default=16000)
    ap.add_argument("--control-port", type=int, default=16010)
    ap.add_argument("--repeat", type=int, default=5, help="one-client synch runs (median)")
    ap.add_argument(
        "--agents",
        default="c,python",
        help="agent kinds to measure with, in order: c (bench/agent.c, needs cc), python",
    )
    args = ap.parse_args()
    results = {}
    port, cport = args.port, args.control_port
    for kind in args.agents.split(","):
        try:
            agent = agent_command(kind)
        except (OSError, subprocess.CalledProcessError) as exc:
            print(f"skipping the {kind} agent: cannot build bench/agent.c ({exc})")
            continue
        results[f"synch_1_{kind}"] = synch(
            1, args.problems, args.synch_seconds, port, cport, agent, repeat=args.repeat
        )
        results[f"synch_22_{kind}"] = synch(
            22, args.problems // 10, args.synch_seconds, port + 1, cport + 1, agent
        )
        results[f"realtime_22_{kind}"] = realtime(
            22, args.realtime_seconds, port + 2, cport + 2, agent
        )
        if kind == "c":
            # the same with agents that poll instead of sleeping in epoll_wait: no wake-up of
            # a sleeping (virtual) CPU between a (think) and its answer, or in a stamp
            results["synch_1_c_poll"] = synch(
                1,
                args.problems,
                args.synch_seconds,
                port + 1,
                cport + 1,
                agent,
                "synch-poll",
                repeat=args.repeat,
            )
            results["realtime_22_c_poll"] = realtime(
                22, args.realtime_seconds, port + 3, cport + 3, agent, "realtime-poll"
            )
        port, cport = port + 4, cport + 4
    for name, r in results.items():
        print(name, json.dumps(r))
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "daemon.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
