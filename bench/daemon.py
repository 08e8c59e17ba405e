"""The daemon's speed and timing, with agents in another process over loopback UDP, side by
side with rcssserver 19 where ``RCSSSERVER`` names a binary (built outside the repo).

    RCSSSERVER=/path/to/rcssserver python bench/daemon.py [--clients 1,11,22] [--agents c,python]

Agents: ``c`` (bench/agent.c, compiled here with cc: an agent that costs next to nothing, so
the figures are the servers') and ``python`` (a selector loop, like the simple Python
clients the issue's rcssserver figures were measured with). The same agent runs against
both servers, by turns, in one run.

* synch mode, in **problems per second** over every client, and cycles per second a
  client (problems / clients): each client answers every (think) at once with a body
  command and (done) and stamps the (think)s; the rate is taken over the window in which
  every client was presenting, after the problems were queued (ours: a problem per client
  per cycle, fed while paused; each client's cycles its own) or after play_on (rcssserver,
  ``synch_micro_sleep=0``, put in play_on by a trainer first: before kick-off it sleeps
  50 ms a cycle; one cycle for all, so its problems/s are cycles x clients);
* realtime: the sense_body period seen by 22 clients, mean error against 100 ms and the p99
  jitter (|period - median|), as the clients timestamp the datagrams.

Prints a table, and writes bench/results/daemon.json. Loopback only; every loop bounded.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from fakeserver.commands.processes import Daemon  # noqa: E402 (after the path is set)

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
                stamps[key.data].append(time.monotonic())
                s.send(b"(dash 50)\0")
                s.send(b"(done)\0")
        elif data.startswith(b"(sense_body"):
            stamps[key.data].append(time.monotonic())
            s.send(b"(dash 50)\0")  # an answer a cycle, as agents give
print(json.dumps({"thinks": thinks, "stamps": stamps}), flush=True)
"""


TRACE = ROOT.parent / "shared" / "data" / "helios_base_l_7.jsonl.gz"


def _recorded(problems: int):
    """A sequence of ``problems`` problems of the shared helios-base game (its real sees,
    about 14 objects each), the game again from its start where it has fewer."""
    import attrs

    from fakeserver.bridge.importer import import_any
    from sequences.cases.case import CaseBase
    from sequences.connecting.build import episode_stretch

    cb, _ = import_any([str(TRACE)])
    e = cb.episodes[0]
    seq = episode_stretch(CaseBase((e,)), e.id, e.cases[0].time, e.cases[-1].time)
    game = seq.problems
    return attrs.evolve(seq, problems=(game * (problems // len(game) + 1))[:problems])


def _feed_long_sequence(server, problems: int, n_clients: int, scenes: str = "numbered") -> None:
    from sequences.cases.seqfile import sequence_to_lines

    from helpers import numbered_sequence

    if scenes == "recorded":
        import json as _json

        lines = list(sequence_to_lines(_recorded(problems)))
        header = _json.loads(lines[0])
    with server.client() as c:
        # paused while the feeds are queued, so that every client's problems start together
        assert c.request({"op": "pause"})["ok"]
        for i in range(n_clients):
            team = "A" if i < 11 else "B"
            unum = i % 11 + 1
            name = f"bench-{team}-{unum}"
            if scenes == "recorded":  # the same problems, each feed a sequence of its own
                text = [_json.dumps({**header, "id": name}, separators=(",", ":")), *lines[1:]]
            else:
                text = list(sequence_to_lines(numbered_sequence(problems, name)))
            reply = c.request({"op": "feed", "sequence": text, "to": f"{team}:{unum}"})
            assert reply["ok"], reply
        assert c.request({"op": "resume"})["ok"]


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
    want_status: bool = False,
    agent: list[str] | None = None,
    agent_mode: str | None = None,
    extra: list[str] | None = None,
    scenes: str = "numbered",
) -> dict:
    fd, log = tempfile.mkstemp(suffix=".jsonl")
    os.close(fd)
    # back once its control socket answers (the UDP port is bound before it does: a fixed
    # sleep lost the agents' inits on a slow start)
    server = Daemon(
        ["--clock", mode, "--case-log", log, "--log-level", "warning", *(extra or [])],
        port=port, control="tcp", cwd=ROOT, ready_s=30,
    )  # fmt: skip
    sampler = CpuSampler(server.process.pid)
    try:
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
        t_ready = time.monotonic()
        if problems:
            _feed_long_sequence(server, problems, n_clients, scenes)
        t_feed = time.monotonic()  # resumed: the problems start now
        if t_feed - t_ready > 0.8 * seconds:
            print(
                f"warning: feeding {problems} problems to each of {n_clients} clients took "
                f"{t_feed - t_ready:.1f} s of the agents' {seconds:g} s: raise --synch-seconds",
                file=sys.stderr,
            )
        out = json.loads(agents.stdout.readline())
        status = None
        if want_status:
            with server.client() as c:
                status = c.request({"op": "status"})
        agents.wait(timeout=seconds + 10)
    finally:
        sampler.stop()
        server.stop()
    Path(log).unlink()
    return {"out": out, "t_feed": t_feed, "status": status, "cpu": sampler}


def problems_per_s(all_stamps: list[list[float]], since: float, cycles: int) -> tuple[float, int, float, float]:
    """Problems per second over every client: each client's first ``cycles`` (think)s from
    ``since`` on (later ones would be idle cycles), all of them over the span from the first
    to the last. The same measure for a daemon whose clients each have their cycles (one
    may finish before another) and for rcssserver's one cycle for all (there it is cycles x
    clients). Returns the rate, the problems it is over and the span."""
    got = [[t for t in stamps if t >= since][:cycles] for stamps in all_stamps]
    got = [g for g in got if g]
    if not got:
        return 0.0, 0, 0.0, 0.0
    t0, t1 = min(g[0] for g in got), max(g[-1] for g in got)
    n = sum(len(g) for g in got) - 1
    if t1 <= t0 or n < 1:
        return 0.0, 0, 0.0, 0.0
    return n / (t1 - t0), n, t0, t1


class CpuSampler:
    """A server process's CPU time, user and kernel, read from /proc every 50 ms on a thread,
    so that the CPU a measured window of cycles took is known the same way for both servers
    (where the time goes: the server's own work, or the kernel's sends and receives)."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.samples: list[tuple[float, float, float]] = []  # (monotonic, user s, system s)
        self._stop = threading.Event()
        self._tick = os.sysconf("SC_CLK_TCK")
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            try:
                fields = Path(f"/proc/{self.pid}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                return
            self.samples.append((time.monotonic(), int(fields[11]) / self._tick, int(fields[12]) / self._tick))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def between(self, t0: float, t1: float) -> tuple[float, float] | None:
        """(user, system) CPU seconds from t0 to t1, interpolated between samples."""
        xs = self.samples
        if len(xs) < 2 or t0 < xs[0][0] or t1 > xs[-1][0] or t1 <= t0:
            return None

        def at(t):
            for (ta, ua, sa), (tb, ub, sb) in zip(xs, xs[1:], strict=False):
                if ta <= t <= tb:
                    f = (t - ta) / (tb - ta) if tb > ta else 0.0
                    return ua + f * (ub - ua), sa + f * (sb - sa)
            return xs[-1][1], xs[-1][2]

        (u0, s0), (u1, s1) = at(t0), at(t1)
        return u1 - u0, s1 - s0


def _cpu_per_cycle(sampler: CpuSampler, rate: float, t0: float, t1: float) -> tuple[float, float] | None:
    """The server's CPU a problem over the window, us (user, kernel), ``rate`` its problems/s."""
    cpu = sampler.between(t0, t1)
    if cpu is None or rate <= 0:
        return None
    cycles = rate * (t1 - t0)
    return cpu[0] / cycles * 1e6, cpu[1] / cycles * 1e6


def synch(
    n_clients: int,
    problems: int,
    seconds: float,
    port: int,
    agent,
    agent_mode=None,
    repeat: int = 1,
    extra: list[str] | None = None,
    scenes: str = "numbered",
) -> dict:
    """Cycles per second over ``repeat`` runs (a fresh daemon each, ``extra`` on its command
    line), with ``problems`` queued per client: the median, and the slowest and fastest run
    (the machines are shared: one run is one sample). Problems per second are cycles x
    clients."""
    rates, measured, cpus = [], 0, []
    for _ in range(repeat):
        r = _run(
            "synch", n_clients, problems, seconds, port, agent=agent, agent_mode=agent_mode,
            extra=extra, scenes=scenes,
        )
        rate, measured, t0, t1 = problems_per_s(r["out"]["stamps"], r["t_feed"], problems)
        if measured == 0:
            print(f"warning: no problem presented within --synch-seconds {seconds:g} ({n_clients} clients)", file=sys.stderr)
            continue
        rates.append(rate / n_clients)  # cycles a client (a problem each)
        cpus.append(_cpu_per_cycle(r["cpu"], rate, t0, t1))
    return _rates(rates, n_clients, measured, cpus)


def _rates(rates: list[float], n_clients: int, measured: int, cpus=()) -> dict:
    med = statistics.median(rates) if rates else 0.0  # (no run measured anything)
    cpus = [c for c in cpus if c is not None]
    cpu = {}
    if cpus:
        cpu = {
            "server_user_us_per_problem": round(statistics.median(c[0] for c in cpus), 1),
            "server_kernel_us_per_problem": round(statistics.median(c[1] for c in cpus), 1),
        }
    return {
        **cpu,
        "clients": n_clients,
        "cycles_measured": measured,
        "runs": len(rates),
        "cycles_per_s": round(med, 1),
        "slowest": round(min(rates, default=0.0), 1),
        "fastest": round(max(rates, default=0.0), 1),
        "problems_per_s": round(med * n_clients, 1),
    }


def synch_rcssserver(
    binary: str, n_clients: int, cycles: int, seconds: float, port: int, agent, repeat: int = 1
) -> dict:
    """The same client against rcssserver 19 (``binary``, built outside the repo) in synch
    mode with ``synch_micro_sleep=0``: a trainer puts it in play_on first (before kick-off
    rcssserver sleeps 50 ms a cycle), the clients then connect; cycles per second over the
    first ``cycles`` thinks a client gets."""
    rates, measured, cpus = [], 0, []
    for _ in range(repeat):
        home = tempfile.mkdtemp()
        cmd = [
            binary,
            f"server::port={port}",
            f"server::coach_port={port + 1}",
            f"server::olcoach_port={port + 2}",
            "server::synch_mode=true",
            "server::synch_micro_sleep=0",
            "server::half_time=-1",
            "server::game_logging=false",
            "server::text_logging=false",
            "server::keepaway_logging=false",
            "server::auto_mode=false",
            "server::coach=true",  # a trainer may connect (and change the play mode)
            f"server::game_log_dir={home}",
            f"server::text_log_dir={home}",
        ]
        server = subprocess.Popen(
            cmd,
            cwd=home,
            env={**os.environ, "HOME": home},
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        sampler = CpuSampler(server.pid)
        trainer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            trainer.bind(("127.0.0.1", 0))
            trainer.settimeout(0.2)
            for _ in range(100):  # until it listens: at most 20 s
                trainer.sendto(b"(init (version 19))\0", ("127.0.0.1", port + 1))
                try:
                    _, addr = trainer.recvfrom(65536)
                    break
                except OSError:
                    continue
            else:
                raise RuntimeError(f"{binary} did not answer a trainer on port {port + 1}")
            trainer.sendto(b"(change_mode play_on)\0", addr)
            t_play_on = time.monotonic()
            agents = subprocess.Popen(
                [*agent, str(port), str(n_clients), "synch", str(seconds)],
                stdout=subprocess.PIPE,
                text=True,
            )
            assert agents.stdout.readline().strip() == "ready"
            out = json.loads(agents.stdout.readline())
            agents.wait(timeout=seconds + 10)
        finally:
            sampler.stop()
            trainer.close()
            server.terminate()
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait(timeout=10)
        rate, measured, t0, t1 = problems_per_s(out["stamps"], t_play_on, cycles)
        rates.append(rate / n_clients)
        cpus.append(_cpu_per_cycle(sampler, rate, t0, t1))
    return _rates(rates, n_clients, measured, cpus)


def realtime(
    n_clients: int, seconds: float, port: int, agent, agent_mode=None, problems: int = 0
) -> dict:
    """The sense_body period the clients see; with ``problems`` queued per client (the case
    log written every cycle, fsync'ed on its own thread), or idle."""
    r = _run(
        "realtime",
        n_clients,
        problems,
        seconds,
        port,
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
        "problems_per_client": problems,
        "periods": len(periods),
        "mean_period_ms": round(mean, 3),
        "mean_error_pct": round((mean - 100.0) / 100.0 * 100.0, 3),
        "median_ms": round(med, 3),
        "p99_jitter_ms": round(p99, 3),
        # the daemon's own view: how late each cycle started and when its sends were done (ms)
        "server_side": r["status"]["timing_ms"] if r["status"] else None,
    }


#: cycles measured per client, by clients: a problem queued for each
CYCLES = {1: 12000, 11: 3000, 22: 2000}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--cycles-scale", type=float, default=1.0, help=f"times the cycles per run {CYCLES}"
    )
    ap.add_argument(
        "--synch-seconds", type=float, default=30.0,
        help="how long the agents run in each synch run, feeding included (default 30)",
    )
    ap.add_argument("--realtime-seconds", type=float, default=6.0)
    ap.add_argument("--port", type=int, default=16000)
    ap.add_argument("--repeat", type=int, default=3, help="synch runs per figure (median)")
    ap.add_argument("--clients", default="1,11,22", help="synch client counts")
    ap.add_argument("--no-realtime", action="store_true")
    ap.add_argument(
        "--scenes",
        choices=["numbered", "recorded"],
        default="numbered",
        help="the problems queued: numbered (a ball and a few objects, the tests' sequences) or "
        "recorded (the shared helios-base game, real sees of about 14 objects)",
    )
    ap.add_argument(
        "--prepared-problems",
        type=int,
        help="the daemon's --prepared-problems (its default holds past 10,000 problems as lines, "
        "as a campaign's long queue is held; a larger figure measures feeds held decoded)",
    )
    ap.add_argument(
        "--daemon-args",
        default="",
        help="more of the daemon's options for our measurement, as one string "
        "(for example '--compile-workers 0')",
    )
    ap.add_argument(
        "--also-uncompiled",
        action="store_true",
        help="measure ours a second time with --compile-workers -1 (problems made ready in "
        "the loop, the design before compiled problems), in the same run",
    )
    ap.add_argument(
        "--agents",
        default="c,python",
        help="agent kinds to measure with, in order: c (bench/agent.c, needs cc), python",
    )
    args = ap.parse_args()
    rcss = os.environ.get("RCSSSERVER")
    results = {}
    port = args.port
    rows = []
    for kind in args.agents.split(","):
        try:
            agent = agent_command(kind)
        except (OSError, subprocess.CalledProcessError) as exc:
            print(f"skipping the {kind} agent: cannot build bench/agent.c ({exc})")
            continue
        for n in (int(x) for x in args.clients.split(",")):
            cycles = max(100, int(CYCLES.get(n, 2000) * args.cycles_scale))
            extra = [] if args.prepared_problems is None else ["--prepared-problems", str(args.prepared_problems)]
            extra += args.daemon_args.split()
            ours = synch(
                n, cycles, args.synch_seconds, port, agent, repeat=args.repeat, extra=extra,
                scenes=args.scenes,
            )
            results[f"synch_{n}_{kind}"] = ours
            before = None
            if args.also_uncompiled:
                before = synch(
                    n, cycles, args.synch_seconds, port, agent, repeat=args.repeat,
                    extra=[*extra, "--compile-workers", "-1"], scenes=args.scenes,
                )
                results[f"synch_{n}_{kind}_uncompiled"] = before
            theirs = None
            if rcss:
                # the same client, the same cycles, run by turns with ours
                theirs = synch_rcssserver(
                    rcss, n, cycles, args.synch_seconds, port + 20, agent, repeat=args.repeat
                )
                results[f"synch_{n}_{kind}_rcssserver"] = theirs
            rows.append((kind, n, ours, theirs, before))
            print(kind, n, "ours", json.dumps(ours), "rcssserver", json.dumps(theirs),
                  "uncompiled", json.dumps(before), flush=True)  # fmt: skip
        if not args.no_realtime:
            results[f"realtime_22_{kind}"] = realtime(
                22, args.realtime_seconds, port + 2, agent
            )
            # presenting: a problem per client every cycle, each logged
            results[f"realtime_22_{kind}_presenting"] = realtime(
                22, args.realtime_seconds, port + 2, agent,
                problems=int(args.realtime_seconds * 10) + 20,
            )
        if kind == "c" and not args.no_realtime:
            # agents that poll instead of sleeping in epoll_wait: no wake-up of a sleeping
            # (virtual) CPU in a stamp
            results["realtime_22_c_poll"] = realtime(
                22, args.realtime_seconds, port + 3, agent, "realtime-poll"
            )
        port = port + 4
    for name, r in results.items():
        print(name, json.dumps(r))
    print()
    def cpu(r):
        if not r or "server_user_us_per_problem" not in r:
            return "?"
        return f"{r['server_user_us_per_problem']:,.0f} + {r['server_kernel_us_per_problem']:,.0f}"

    print("| agent | clients | fakeserver problems/s (cycles/s a client) | rcssserver 19 problems/s "
          "(cycles/s) | ratio | fakeserver CPU a problem, us (user + kernel) | rcssserver CPU a problem "
          "| uncompiled problems/s | its CPU a problem |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for kind, n, ours, theirs, before in rows:
        t = f"{theirs['problems_per_s']:,.0f} ({theirs['cycles_per_s']:,.0f})" if theirs else "(RCSSSERVER not set)"
        ratio = f"{ours['problems_per_s'] / theirs['problems_per_s']:.2f}" if theirs else ""
        b = f"{before['problems_per_s']:,.0f}" if before else ""
        print(
            f"| {kind} | {n} | {ours['problems_per_s']:,.0f} ({ours['cycles_per_s']:,.0f}; "
            f"{ours['slowest'] * n:,.0f}-{ours['fastest'] * n:,.0f}) | {t} | {ratio} | {cpu(ours)} | {cpu(theirs)} "
            f"| {b} | {cpu(before) if before else ''} |"
        )
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "daemon.json").write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
