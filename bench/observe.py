"""Added latency of ``fakeserver observe``: 22 players, each datagram timed from the server's
send to the agent's receive, straight and through the proxy, side by side in one run.

    python bench/observe.py [--players 22] [--cycles 300] [--relay-floor]

Three processes: a stand-in server (this file with ``--role server``: an init port, a
dedicated port per player as rcssserver has, and every 100 ms a burst of one sense_body and one
see of a real size to every player, all at once), the agents (this process: 22 sockets,
each answering every sense_body with a ``(dash)``), and for the second pass the proxy (``python
-m fakeserver observe``, recording gzip as it does by default). Every datagram carries its send
time (CLOCK_MONOTONIC, one clock for all processes on the machine). Prints per direction the
delay quantiles straight and through the proxy, the added delay (through minus straight, per
quantile), datagrams lost, and the proxy's recording size; with ``--relay-floor`` a third pass
through ``bench/relay.c``, a relay in C that forwards the same way and records nothing (what
any relay adds on this machine); writes
``bench/results/observe.json``.
"""

from __future__ import annotations

import argparse
import json
import selectors
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SEE_PAD = "((f c) 10.5 3) " * 95  # about the size of a v19 see in an 11 v 11 game (1.5 KB)


def udp(port: int = 0) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    s.bind(("127.0.0.1", port))
    return s


# ------------------------------------------------------------------------------- the server


def read_commands(sel, until: float, delays: list[float]) -> None:
    """Every agent command that comes until ``until``: its one-way delay (each carries its
    send time, ``(dash T)``)."""
    while (now := time.monotonic()) < until:
        for key, _ in sel.select(until - now):
            while True:
                try:
                    data = key.fileobj.recv(65536)
                except BlockingIOError:
                    break
                delays.append(time.monotonic() - float(data[6:].split(b")", 1)[0]))


def serve(port_file: str, players: int, cycles: int) -> None:
    init = udp()
    Path(port_file).write_text(str(init.getsockname()[1]))
    dedicated = []
    while len(dedicated) < players:  # init: answer from a dedicated port, as rcssserver does
        data, addr = init.recvfrom(65536)
        sock = udp()
        sock.setblocking(False)
        unum = len(dedicated) + 1
        sock.sendto(f"(init l {unum} before_kick_off)\0".encode(), addr)
        dedicated.append((sock, addr))
    sel = selectors.DefaultSelector()
    for sock, _ in dedicated:
        sel.register(sock, selectors.EVENT_READ)
    c2s: list[float] = []
    start = time.monotonic() + 0.3
    for cycle in range(1, cycles + 1):
        due = start + cycle * 0.1
        read_commands(sel, due, c2s)  # the agents' commands until the cycle
        for sock, addr in dedicated:
            sock.sendto(f"(sense_body {cycle} (stamp {time.monotonic():.9f}) (view_mode high normal))\0".encode(), addr)
        for sock, addr in dedicated:
            sock.sendto(f"(see {cycle} (stamp {time.monotonic():.9f}) {SEE_PAD})\0".encode(), addr)
    read_commands(sel, time.monotonic() + 0.5, c2s)
    for sock, addr in dedicated:
        sock.sendto(b"(bye)\0", addr)
    print(json.dumps({"c2s": c2s, "received": len(c2s)}))


# ------------------------------------------------------------------------------- the agents


def agents(target: tuple[str, int], players: int, cycles: int) -> dict:
    socks = [udp() for _ in range(players)]
    for s in socks:
        s.sendto(b"(init Bench (version 19))\0", target)
    peers = []
    for s in socks:
        s.settimeout(10)
        _, addr = s.recvfrom(65536)
        peers.append(addr)
        s.setblocking(False)
    sel = selectors.DefaultSelector()
    for s, peer in zip(socks, peers, strict=True):
        sel.register(s, selectors.EVENT_READ, peer)
    s2c: list[float] = []
    byes = 0
    deadline = time.monotonic() + cycles * 0.1 + 10
    while byes < players and time.monotonic() < deadline:
        for key, _ in sel.select(1.0):
            while True:
                try:
                    data = key.fileobj.recv(65536)
                except BlockingIOError:
                    break
                now = time.monotonic()
                if data.startswith(b"(bye)"):
                    byes += 1
                    continue
                s2c.append(now - float(data.split(b"(stamp ", 1)[1].split(b")", 1)[0]))
                if data.startswith(b"(sense_body"):
                    key.fileobj.sendto(f"(dash {time.monotonic():.9f})".encode(), key.data)
    for s in socks:
        s.close()
    return {"s2c": s2c}


def build_relay() -> str:
    """bench/relay.c compiled into a temporary directory (the floor: a relay in C)."""
    out = Path(tempfile.mkdtemp()) / "relay"
    subprocess.run(["cc", "-O2", "-o", str(out), str(ROOT / "bench" / "relay.c")], check=True, timeout=60)
    return str(out)


def one_pass(players: int, cycles: int, proxy: bool, workdir: Path, relay: str | None = None) -> dict:
    port_file = workdir / "port"
    port_file.unlink(missing_ok=True)
    server = subprocess.Popen(
        [sys.executable, __file__, "--role", "server", "--port-file", str(port_file),
         "--players", str(players), "--cycles", str(cycles)],
        stdout=subprocess.PIPE, text=True,
    )
    while not port_file.exists() or not port_file.read_text():
        time.sleep(0.01)
    port = int(port_file.read_text())
    target = ("127.0.0.1", port)
    observer = None
    if proxy:
        traces = workdir / "traces"
        observer = subprocess.Popen(
            [sys.executable, "-m", "fakeserver", "observe", "--server", f"127.0.0.1:{port}",
             "--listen", "127.0.0.1:0", "-o", str(traces)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        )
        line = observer.stderr.readline()
        while not line.startswith("observe:"):
            line = observer.stderr.readline()
        listen = int(line.split("agents to ", 1)[1].split(",", 1)[0].rsplit(":", 1)[1])
        target = ("127.0.0.1", listen)
    floor = None
    if relay is not None:
        probe = udp()
        listen = probe.getsockname()[1]
        probe.close()
        floor = subprocess.Popen([relay, str(port), str(listen), str(cycles * 0.1 + 20)], stdout=subprocess.PIPE, text=True)
        assert floor.stdout.readline().strip() == "ready"
        target = ("127.0.0.1", listen)
    got = agents(target, players, cycles)
    out, _ = server.communicate(timeout=60)
    if floor is not None:
        floor.kill()
        floor.wait(timeout=10)
    result = {**got, **json.loads(out)}
    if observer is not None:
        observer.terminate()
        observer.wait(timeout=30)
        summary = json.loads((workdir / "traces" / "summary.json").read_text())
        result["forwarder_cpu_s"] = summary["forwarder_cpu_s"]
        result["writer_cpu_s"] = summary["writer_cpu_s"]
        result["forwarded"] = summary["forwarded"]
        result["recorded_lines"] = sum(p["datagrams"]["s2c"] + p["datagrams"]["c2s"] for p in summary["players"])
        result["recorded_bytes"] = sum(f.stat().st_size for f in (workdir / "traces").glob("*.gz"))
    return result


def relay_floor(n: int = 20000) -> float:
    """Microseconds for one receive and one send of a 1.5 KB datagram on loopback in a bare
    Python loop: what any Python relay pays per datagram before it does anything else."""
    a, b = udp(), udp()
    payload = b"x" * 1500
    dest = b.getsockname()
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n // 5):
            a.sendto(payload, dest)
            b.recvfrom(65536)
        best = min(best, (time.perf_counter() - t0) / (n // 5))
    a.close()
    b.close()
    return round(best * 1e6, 2)


def quantiles(xs) -> dict:
    a = np.asarray(xs) * 1000.0
    return {q: round(float(np.quantile(a, p)), 4) for q, p in (("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("max", 1.0))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--role", choices=["bench", "server"], default="bench")
    ap.add_argument("--port-file")
    ap.add_argument("--players", type=int, default=22)
    ap.add_argument("--cycles", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=2, help="straight and proxied passes, alternating")
    ap.add_argument("--relay-floor", action="store_true",
                    help="a third pass through bench/relay.c (a relay in C that records nothing: the floor)")
    args = ap.parse_args(argv)
    if args.role == "server":
        serve(args.port_file, args.players, args.cycles)
        return 0
    expected_s2c = 2 * args.players * args.cycles
    modes = ("straight", "proxy", "c_relay") if args.relay_floor else ("straight", "proxy")
    relay = build_relay() if args.relay_floor else None
    rows = {m: [] for m in modes}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for mode in modes:
                work = Path(tmp) / f"{mode}-{r}"
                work.mkdir()
                rows[mode].append(one_pass(args.players, args.cycles, mode == "proxy", work,
                                           relay if mode == "c_relay" else None))
    report = {"players": args.players, "cycles": args.cycles, "rounds": args.rounds, "unit": "ms per datagram",
              "relay_floor_us": relay_floor()}
    for mode, runs in rows.items():
        s2c = [x for run in runs for x in run["s2c"]]
        c2s = [x for run in runs for x in run["c2s"]]
        report[mode] = {
            "s2c": quantiles(s2c), "c2s": quantiles(c2s),
            "s2c_lost": expected_s2c * len(runs) - len(s2c),
            "c2s_lost": sum(args.players * args.cycles - run["received"] for run in runs),
        }
        if mode == "proxy":
            report[mode]["recorded_lines"] = sum(run["recorded_lines"] for run in runs)
            report[mode]["recorded_bytes"] = sum(run["recorded_bytes"] for run in runs)
            fwd = sum(run["forwarded"] for run in runs)
            report[mode]["forwarder_us_per_datagram"] = round(1e6 * sum(r["forwarder_cpu_s"] for r in runs) / fwd, 1)
            report[mode]["writer_us_per_datagram"] = round(1e6 * sum(r["writer_cpu_s"] for r in runs) / fwd, 1)
    report["added"] = {
        d: {q: round(report["proxy"][d][q] - report["straight"][d][q], 4) for q in ("p50", "p90", "p99")}
        for d in ("s2c", "c2s")
    }
    if args.relay_floor:
        report["added_c_relay"] = {
            d: {q: round(report["c_relay"][d][q] - report["straight"][d][q], 4) for q in ("p50", "p90", "p99")}
            for d in ("s2c", "c2s")
        }
    print(f"{args.players} players, {args.cycles} cycles x {args.rounds} rounds; one-way delay per datagram, ms")
    print(f"{'':10} {'dir':4} {'p50':>8} {'p90':>8} {'p99':>8} {'max':>8} {'lost':>6}")
    for mode in modes:
        for d in ("s2c", "c2s"):
            q = report[mode][d]
            print(f"{mode:10} {d:4} {q['p50']:8.3f} {q['p90']:8.3f} {q['p99']:8.3f} {q['max']:8.3f} {report[mode][d + '_lost']:6d}")
    for label, key in (("added", "added"), ("C relay +", "added_c_relay")):
        for d in ("s2c", "c2s") if key in report else ():
            a = report[key][d]
            print(f"{label:10} {d:4} {a['p50']:8.3f} {a['p90']:8.3f} {a['p99']:8.3f}")
    p = report["proxy"]
    print(f"recorded: {p['recorded_lines']} datagrams, {p['recorded_bytes']} bytes gzip; CPU per datagram: "
          f"forwarder {p['forwarder_us_per_datagram']} us, writer {p['writer_us_per_datagram']} us; "
          f"a bare Python receive + send: {report['relay_floor_us']} us")
    out = ROOT / "bench" / "results" / "observe.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
