"""Where a synch-mode cycle's time goes, per client (issue #12), and the floor under it.

Two measurements, printed side by side in microseconds a problem (one client, one cycle):

* **the daemon's work**, the sans-IO core driven in this process with N clients, each fed
  the shared helios-base game (a recorded stretch: real see sizes), answering every cycle
  with ``(dash 50)`` and ``(done)``:

  - ``make``: ``ServerCore.begin_cycle`` (the last cycle closed, the next problem taken,
    its sense_body and see made);
  - ``think``: the ``(think)`` datagram;
  - ``parse``: both answers received, parsed and run (``receive_dedicated``);
  - ``log``: the case records made, their lines written and flushed together (fsync off
    the loop), as the daemon does;

* **making a problem ready**: its JSON line parsed, the problem built, its see text and
  sense_body template made (what a feed held as lines pays in ``make``, and one held decoded
  when it is fed);

* **the socket floor**: the least a Python synch server can do, over loopback with
  ``bench/agent.c`` as the N clients, with the same epoll-after-a-spin wait as the daemon:
  three pre-made datagrams sent to each client (sense_body, see, think), its two answers
  read, nothing parsed, nothing logged. With ``RCSSSERVER`` naming a binary, the figure
  ``bench/daemon.py`` measures for it beside ours is the anchor: the goal is 1.5x its
  cycles per second.

    python bench/cycle.py [--clients 22] [--cycles 1500] [--feeds decoded|lines|compiled]

Prints the table and writes bench/results/cycle.json. Loopback only; every loop bounded.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import select
import socket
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

from fakeserver.core.servercore import Opened, ServerCore  # noqa: E402
from fakeserver.protocol import ClientConnection, Init  # noqa: E402
from sequences.cases.caselog import CaseLogWriter  # noqa: E402
from sequences.cases.seqfile import read_sequence_text, sequence_to_lines  # noqa: E402


def _sequence_text(cycles: int) -> str:
    """The first ``cycles`` problems of the helios-base game as a sequence file's text."""
    from daemon import _recorded  # the game as bench/daemon.py --scenes recorded queues it

    return "\n".join(sequence_to_lines(_recorded(cycles)))


def work(n: int, cycles: int, feeds: str) -> dict:
    """The core's cost per stage, us a problem (medians over cycles)."""
    core = ServerCore()
    addrs = [("127.0.0.1", 41000 + i) for i in range(n)]
    ids = []
    for i, addr in enumerate(addrs):
        team = "A" if i < 11 else "B"
        got = core.receive_init_port(addr, ClientConnection(19).send(Init(team, 19.0)))
        ids.append(next(o.client for o in got.outputs if isinstance(o, Opened)))
    text = _sequence_text(cycles)
    for i in range(n):
        # each its own sequence read from the text, as fed over the control socket (feeds
        # never share what they decoded)
        if feeds == "compiled":  # as the daemon's compiling workers make them
            from fakeserver.core.compiled import compile_text

            seq = compile_text(text, "<bench>", {19})[0]
        else:
            seq = read_sequence_text(text, "<bench>", feeds == "lines")[0]
        feed = core.new_feed(seq, "bench", ("A" if i < 11 else "B", i % 11 + 1))
        feed.prepare({19})
        core.enqueue([feed])
    stages: dict[str, list[float]] = {"make": [], "think": [], "parse": [], "log": []}
    answer, done = b"(dash 50)\0", b"(done)\0"
    with tempfile.TemporaryDirectory() as tmp:
        writer = CaseLogWriter(Path(tmp) / "cases.jsonl")
        for k in range(cycles):
            t0 = time.perf_counter()
            cycle = core.begin_cycle(k, time.time())
            t1 = time.perf_counter()
            for cid in ids:
                core.think(cid)
            t2 = time.perf_counter()
            for cid, addr in zip(ids, addrs, strict=True):
                core.receive_dedicated(cid, addr, answer)
                core.receive_dedicated(cid, addr, done)
            t3 = time.perf_counter()
            for kind, line in core.record_lines(cycle.records):
                writer.write_line(line, kind)
            writer.flush()  # as the daemon does: the cycle's records flushed together
            t4 = time.perf_counter()
            if k >= 2:  # the first cycles close nothing
                for name, a, b in (("make", t0, t1), ("think", t1, t2), ("parse", t2, t3), ("log", t3, t4)):
                    stages[name].append((b - a) * 1e6 / n)
        writer.sync(wait=False)
        writer.close()
    out = {name: round(statistics.median(xs), 2) for name, xs in stages.items()}
    out["total"] = round(sum(out.values()), 2)
    return out


def preparation(cycles: int) -> dict:
    """What making one problem ready for the wire costs, us (medians over the problems): its
    JSON line parsed, the problem built from it (checked), its see text and sense_body
    template made for v19. A feed held decoded pays this when it is fed (a worker thread,
    under the same interpreter lock), one held as lines in the cycle before the problem's."""
    from fakeserver.bridge.render import see_tail, sense_body_event
    from fakeserver.protocol import SenseBodyTemplate
    from sequences.cases.seqfile import Where, problem_from_json

    lines = _sequence_text(cycles).splitlines()[1:]
    parse, build, see, body = [], [], [], []
    for i, line in enumerate(lines):
        t0 = time.perf_counter()
        obj = json.loads(line)
        t1 = time.perf_counter()
        problem = problem_from_json(obj, Where("<bench>", i + 2), i)
        t2 = time.perf_counter()
        if problem.scene.objects is not None:
            see_tail(problem.scene.objects, 19)
        t3 = time.perf_counter()
        SenseBodyTemplate.of(sense_body_event(0, problem.scene.body), 19)
        t4 = time.perf_counter()
        parse.append(t1 - t0)
        build.append(t2 - t1)
        see.append(t3 - t2)
        body.append(t4 - t3)
    out = {
        name: round(statistics.median(xs) * 1e6, 2)
        for name, xs in (("json_parse", parse), ("problem_build", build), ("see_text", see), ("sense_body", body))
    }
    out["line_bytes"] = int(statistics.median(len(x) for x in lines))
    out["total"] = round(sum(v for k, v in out.items() if k != "line_bytes"), 2)
    return out


def floor(n: int, cycles: int, agent: str, port: int) -> dict:
    """The socket floor, us a problem: pre-made datagrams, nothing parsed or logged."""
    lsock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    lsock.bind(("127.0.0.1", port))
    lsock.settimeout(10)
    seconds = 30.0
    agents = subprocess.Popen([agent, str(port), str(n), "synch", str(seconds)], stdout=subprocess.PIPE, text=True)
    socks = []
    try:
        for i in range(n):
            _, addr = lsock.recvfrom(65536)
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.connect(addr)
            s.send(b"(init l %d before_kick_off)\0" % (i + 1))
            socks.append(s)
        assert agents.stdout.readline().strip() == "ready"
        poll = select.epoll()
        for s in socks:
            s.setblocking(False)
            poll.register(s.fileno(), select.EPOLLIN)
            with contextlib.suppress(BlockingIOError):
                s.recv(65536)  # the change_view
        sb = (
            b"(sense_body 1 (view_mode high narrow) (stamina 8000 1 130600) (speed 0 0) "
            b"(head_angle 0) (kick 0) (dash 0) (turn 0) (say 0) (turn_neck 0) (catch 0) (move 0) "
            b"(change_view 1) (arm (movable 0) (expires 0) (target 0 0) (count 0)) (focus (target "
            b"none) (count 0)) (tackle (expires 0) (count 0)) (collision none) (foul  (charged 0) "
            b"(card none)) (focus_point 0 0))\0"
        )
        see = b"(see 1 " + b" ".join(b"((f r t %d) 40.5 20 0 0)" % j for j in range(20)) + b")\0"
        think = b"(think)\0"
        per = []
        deadline = time.monotonic() + seconds - 2
        for _ in range(cycles):
            if time.monotonic() > deadline:
                break
            t0 = time.perf_counter()
            for s in socks:
                s.send(sb)
                s.send(see)
                s.send(think)
            got = 0
            spin = time.perf_counter() + 0.0002
            while got < n:
                for s in socks:
                    while True:
                        try:
                            d = s.recv(65536)
                        except BlockingIOError:
                            break
                        if d.startswith(b"(done)"):
                            got += 1
                if got < n and time.perf_counter() > spin:
                    poll.poll(0.5)
            per.append((time.perf_counter() - t0) * 1e6)
    finally:
        agents.kill()
        agents.wait(timeout=10)
        lsock.close()
        for s in socks:
            s.close()
    cycle_us = statistics.median(per)
    return {"cycle_us": round(cycle_us, 1), "per_problem_us": round(cycle_us / n, 2), "cycles_per_s": round(1e6 / cycle_us, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=22)
    ap.add_argument("--cycles", type=int, default=1500)
    ap.add_argument(
        "--feeds",
        choices=["decoded", "lines", "compiled"],
        default="compiled",
        help="feeds held decoded, as their JSON lines (made ready in the cycle before), or "
        "compiled (the daemon's default)",
    )
    ap.add_argument("--port", type=int, default=16700)
    args = ap.parse_args()
    from daemon import agent_command

    w = work(args.clients, args.cycles, args.feeds)
    f = floor(args.clients, args.cycles, agent_command("c")[0], args.port)
    total = w["total"] + f["per_problem_us"]
    est = 1e6 / (total * args.clients)
    print(f"{args.clients} clients, {args.cycles} cycles, feeds {args.feeds}: us a problem (medians)")
    print("| stage | us a problem |")
    print("| --- | --- |")
    for name in ("make", "think", "parse", "log"):
        print(f"| {name} | {w[name]} |")
    print(f"| socket floor (send 3, read 2) | {f['per_problem_us']} |")
    print(f"| sum | {total:.2f} (a cycle {total * args.clients:.0f} us: {est:,.0f} cycles/s) |")
    print(f"the floor alone: {f['cycles_per_s']:,.0f} cycles/s")
    prep = preparation(args.cycles)
    print(
        f"making a problem ready (in make for a feed held as lines, at feed time otherwise): "
        f"{prep['total']} us = JSON parse {prep['json_parse']} + problem built {prep['problem_build']} "
        f"+ see text {prep['see_text']} + sense_body {prep['sense_body']} (a {prep['line_bytes']}-byte line); "
        f"for {args.clients} clients {prep['total'] * args.clients / 1000:.2f} ms a cycle"
    )
    out = {"clients": args.clients, "cycles": args.cycles, "feeds": args.feeds, "work_us": w, "floor": f,
           "preparation_us": prep, "estimate_cycles_per_s": round(est, 1)}
    write_results("cycle.json", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
