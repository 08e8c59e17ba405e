"""``fakeserver run``: the loop in one command.

Starts the daemon, launches the experts (a preset or a command template, see
:mod:`expert_adapters.adapter`), waits until each has connected, feeds the sequences, shows a
progress bar while they run, then stops everything (the experts first, terminate then kill,
only the processes it started) and prints a summary: cases logged, each sequence's state, and
precision/recall/F against the known answers when the sequences carry them.
"""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from expert_adapters.adapter import AgentProcess, spec_from
from sequences.caselog import read_caselog
from sequences.evaluation import evaluate, format_table

from ..daemon.control import ControlClient

__all__ = ["run_loop", "free_port", "start_daemon", "stop_daemon"]


def free_port(kind: int) -> int:
    """A free loopback port of ``kind`` (SOCK_DGRAM or SOCK_STREAM), for local runs."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM (a ``timeout`` around the command, a supervisor) ends the run as Ctrl-C does:
    through the ``finally`` that stops the experts' process groups and the daemon."""

    def handler(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: nothing to install
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def start_daemon(
    case_log: str, logdir: Path, clock: str, time_scale: float, options: list[str]
) -> tuple[subprocess.Popen, int, ControlClient]:
    """``fakeserver serve`` as a subprocess on free loopback ports, its log in ``logdir``;
    (process, UDP port, a connected control client) once it answers."""
    port, cport = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_STREAM)
    with (Path(logdir) / "server.log").open("ab") as server_log:
        server = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "fakeserver",
                "serve",
                "--port",
                str(port),
                "--control-port",
                str(cport),
                "--clock",
                clock,
                "--time-scale",
                str(time_scale),
                "--case-log",
                case_log,
                "--log-format",
                "json",
                *options,
            ],
            stderr=server_log,
        )
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise RuntimeError(f"the fake server exited at start (see {logdir}/server.log)")
        try:
            return server, port, ControlClient("127.0.0.1", cport, timeout=30)
        except OSError:
            time.sleep(0.1)
    stop_daemon(server)
    raise RuntimeError("the fake server did not start")


def stop_daemon(server: subprocess.Popen, grace: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``grace`` seconds (a daemon busy preparing a large feed
    may not get to its signal handler in time)."""
    server.terminate()
    try:
        server.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait(timeout=10)


def run_loop(*args, **kwargs) -> dict:
    """:func:`_run_loop`, stopped cleanly by SIGTERM as by Ctrl-C."""
    with _sigterm_as_interrupt():
        return _run_loop(*args, **kwargs)


def _run_loop(
    expert: str,
    players: int,
    sequences: list[str],
    case_log: str,
    *,
    team: str = "Expert",
    expert_dir: str | None = None,
    cwd: str | None = None,
    clock: str = "synch",
    time_scale: float = 1.0,
    timeout: float = 3600.0,
    rcss: list[str] | None = None,
    logdir: str | None = None,
    progress: bool = True,
    goalie_first: bool = False,
    as_observed: bool = False,
    restart_between: bool = False,
    env: dict[str, str] | None = None,
    hold: int = 1,
    relay_say: bool = False,
    out=None,
) -> dict:
    out = sys.stdout if out is None else out
    spec = spec_from(expert, expert_dir, cwd, env)
    rcss = _with_preset_options(spec.server_options, rcss or [])
    logdir = Path(logdir or Path(case_log).with_suffix(".logs"))
    logdir.mkdir(parents=True, exist_ok=True)
    options = [*(["--as-observed"] if as_observed else []), *(["--relay-say"] if relay_say else [])]
    server, port, client = start_daemon(case_log, logdir, clock, time_scale, [*options, *rcss])
    agents: list[AgentProcess] = []
    try:
        with client:
            total = 0
            places = [(n + 1, n == 0 and goalie_first) for n in range(players)]
            if as_observed:  # queued first, so that each init is placed as observed
                queued = sequences[:1] if restart_between else sequences
                total = _feed(client, queued, hold)
                places = _observed_places(queued, players, goalie_first)
            for n, (unum, goalie) in enumerate(places):
                a = AgentProcess(spec, "127.0.0.1", port, team, unum, goalie, logdir, n + 1)
                a.start()
                agents.append(a)
                if as_observed:
                    # one at a time: the n-th init takes the n-th observed player, the one
                    # its command line ({unum}, {goalie}) names
                    _wait_live(client, agents, n + 1, logdir)
            _wait_live(client, agents, players, logdir)
            if restart_between:
                # one sequence file at a time, fresh experts for each but the first
                for k, path in enumerate(sequences):
                    if k:
                        for a in agents:
                            a.stop()
                        _wait_live(client, [], 0, logdir)  # the daemon has seen them go
                        if as_observed:
                            _feed(client, [path], hold)
                        for n, a in enumerate(agents):
                            a.start()
                            if as_observed:
                                _wait_live(client, agents, n + 1, logdir)
                        _wait_live(client, agents, players, logdir)
                    if not as_observed:
                        _feed(client, [path], hold)
                    _progress(client, 0, timeout, False, out)
            else:
                if not as_observed:
                    total = _feed(client, sequences, hold)
                _progress(client, total, timeout, progress, out)
            status = client.request({"op": "status"})
    finally:
        for a in agents:
            a.stop()
        stop_daemon(server)
    cases = read_caselog(case_log).cases
    known = [
        (c.answer.name, c.action.name)
        for c in cases
        if c.answer is not None and c.role == "target"  # warm-ups are not scored
    ]
    result = {"cases": len(cases), "feeds": status["feeds"]}
    print(f"{len(cases)} cases in {case_log}", file=out)
    for f in status["feeds"]:
        print(f"  {f['sequence']}: {f['state']}, {f['presented']}/{f['problems']}", file=out)
    if known:
        ev = evaluate(known)
        print(format_table(ev), file=out)
        result["global_f"] = ev.global_f
    return result


def _live(client: ControlClient) -> int:
    return sum(c["state"] != "gone" for c in client.request({"op": "status"})["clients"])


def _wait_live(
    client: ControlClient, agents: list, n: int, logdir: Path, seconds: float = 30
) -> None:
    """Until exactly ``n`` clients are connected (not gone)."""
    deadline = time.monotonic() + seconds
    while _live(client) != n:
        dead = [a for a in agents if not a.running]
        if dead:
            raise RuntimeError(f"expert {dead[0].number} exited before connecting (see {logdir})")
        if time.monotonic() > deadline:
            raise RuntimeError(f"{_live(client)} experts connected, expected {n}")
        time.sleep(0.05)


def _with_preset_options(preset: tuple[str, ...], given: list[str]) -> list[str]:
    """The preset's server options the user did not give otherwise, then the user's."""
    named = {w.lstrip("-").split("=", 1)[0] for w in given}
    return [w for w in preset if w.split("=", 1)[0] not in named] + list(given)


def _observed_team(paths: list[str], as_observed: bool) -> str:
    """The first sequence's observed team when the experts play the observed players (the
    scenes name their teammates by it), else ``Expert``."""
    if as_observed:
        from sequences.seqfile import read_headers

        for path in paths:
            team = next((h.team for h in read_headers(path) if h.team), None)
            if team:
                return team
    return "Expert"


def _observed_places(paths: list[str], players: int, goalie_first: bool) -> list[tuple[int, bool]]:
    """(unum, goalie) of the observed players the first ``players`` inits will be placed as
    (the daemon places each init at the observed player of the next queued sequence whose
    place is free), for the experts' command lines; rcssserver's order after those."""
    from sequences.seqfile import read_headers

    places: list[tuple[int, bool]] = []
    seen: set = set()
    for path in paths:
        for h in read_headers(path):
            if h.unum is not None and (h.side, h.unum) not in seen:
                seen.add((h.side, h.unum))
                places.append((h.unum, h.goalie))
    places = places[:players]
    taken = {u for u, _ in places}
    rest = [u for u in range(1, 12) if u not in taken]
    while len(places) < players:
        places.append((rest.pop(0), goalie_first and not places))
    return places


def _feed(client: ControlClient, sequences: list[str], hold: int = 1) -> int:
    total = 0
    for path in sequences:
        request = {"op": "feed", "path": str(Path(path).resolve())}
        if hold > 1:
            request["hold"] = hold
        reply = client.request(request)
        if not reply["ok"]:
            raise RuntimeError(reply["error"])
        total += sum(f["problems"] for f in reply["fed"])
    return total


def _progress(client: ControlClient, total: int, timeout: float, show: bool, out) -> None:
    deadline = time.monotonic() + timeout
    if show and getattr(out, "isatty", lambda: False)():
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

        with Progress(
            "[progress.description]{task.description}",
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
        ) as bar:
            task = bar.add_task("problems", total=total)
            while time.monotonic() < deadline:
                st = client.request({"op": "status"})
                bar.update(task, completed=sum(f["presented"] for f in st["feeds"]))
                if all(f["state"] in ("done", "incomplete") for f in st["feeds"]):
                    return
                time.sleep(0.2)
    else:
        reply = client.request({"op": "wait", "timeout": timeout}, timeout=timeout + 5)
        if reply.get("timed_out"):
            raise RuntimeError("the sequences did not finish in time")
        return
    raise RuntimeError("the sequences did not finish in time")


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="daemon, experts, sequences, cases: the loop in one command")
    p.add_argument(
        "--expert",
        required=True,
        help="a preset (krislet, cmunited, helios, stub-reactive, "
        "stub-memory) or a command template with {host} {port} {team} {unum} {goalie}",
    )
    p.add_argument("--expert-dir", default=None, help="where the preset's binary is")
    p.add_argument("--cwd", default=None, help="working directory of the experts")
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an environment variable for the experts (repeat for several)",
    )
    p.add_argument("--players", type=int, default=1)
    p.add_argument(
        "--team",
        default=None,
        help="the experts' team name (default: with --as-observed the observed team's, else Expert)",
    )
    p.add_argument("--goalie-first", action="store_true", help="the first expert plays goalie")
    p.add_argument(
        "--as-observed",
        action="store_true",
        help="each expert plays the observed player of a sequence, in the observed game's setup",
    )
    p.add_argument(
        "--restart-between",
        action="store_true",
        help="one sequence file at a time, with the experts restarted before each",
    )
    p.add_argument("--sequences", nargs="+", required=True)
    p.add_argument("--clock", choices=["synch", "realtime"], default="synch")
    p.add_argument("--time-scale", type=float, default=1.0)
    p.add_argument("--timeout", type=float, default=3600.0)
    p.add_argument(
        "--hold",
        type=int,
        default=1,
        metavar="K",
        help="show each problem for K cycles and take the first answer over them (for agents "
        "that act on their own timer, as Krislet does)",
    )
    p.add_argument(
        "--relay-say",
        action="store_true",
        help="relay the experts' says to each other by rcssserver's hearing rules",
    )
    p.add_argument("-o", "--output", required=True, help="the case log")


def main(args, rcss_words: list[str]) -> int:
    from .run import run_loop

    if not 1 <= args.players <= 22:
        print("fakeserver run: --players must be 1..22", file=sys.stderr)
        return 2
    if not 1 <= args.hold <= 100:
        print("fakeserver run: --hold must be 1..100 cycles", file=sys.stderr)
        return 2
    from .common import parse_env

    try:
        env = parse_env(args.env)
    except ValueError as exc:
        print(f"fakeserver run: {exc}", file=sys.stderr)
        return 2
    from .common import check_sequence_files

    check_sequence_files(args.sequences)  # before a daemon or an expert starts
    try:
        run_loop(
            args.expert,
            args.players,
            args.sequences,
            args.output,
            team=args.team or _observed_team(args.sequences, args.as_observed),
            expert_dir=args.expert_dir,
            cwd=args.cwd,
            clock=args.clock,
            time_scale=args.time_scale,
            timeout=args.timeout,
            rcss=rcss_words,
            goalie_first=args.goalie_first,
            as_observed=args.as_observed,
            restart_between=args.restart_between,
            env=env,
            hold=args.hold,
            relay_say=args.relay_say,
        )
    except (RuntimeError, ValueError) as exc:
        print(f"fakeserver run: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print(f"fakeserver run: stopped ({exc or 'interrupted'}); experts and daemon stopped", file=sys.stderr)
        return 130
    return 0
