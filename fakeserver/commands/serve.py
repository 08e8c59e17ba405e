"""``fakeserver serve``: the fake rcssserver (UDP 6000) and its control socket."""

from __future__ import annotations

import sys
from pathlib import Path

from .common import add_control_args, configure_logging, control_address, count_arg, usable_cores

__all__ = ["add_parser", "main"]


#: compiling workers unless told: a core each (of those this process may use), at most four
DEFAULT_COMPILE_WORKERS = min(4, usable_cores())


def add_parser(sub) -> None:
    p = sub.add_parser(
        "serve",
        help="run the fake server (UDP 6000) and its control socket",
        description="Run the fake rcssserver. rcssserver-style options "
        "(server::port=6000, player::player_types=7, include=FILE) are accepted too.",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="init port (default server::port, 6000)")
    p.add_argument(
        "--clock",
        choices=["realtime", "synch"],
        default=None,
        help="realtime (100 ms cycles) or synch ((think)/(done)); default from server::synch_mode, which follows it",
    )
    p.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="realtime faster than real time (2 = 50 ms cycles)",
    )
    p.add_argument(
        "--synch-spin",
        type=float,
        default=0.2,
        metavar="MS",
        help="synch mode: read the clients' sockets this long without yielding before "
        "waiting for (done) (default 0.2 ms; 0 never spins)",
    )
    p.add_argument(
        "--relay-say",
        action="store_true",
        help="relay each player's say to the other players as hear, by rcssserver's hearing "
        "rules (off by default: a problem's hear comes from its sequence)",
    )
    p.add_argument(
        "--compile-workers",
        type=int,
        default=DEFAULT_COMPILE_WORKERS,
        help="worker processes that read fed sequences and compile their problems for the "
        "wire, off the clock's process, a large file in parts at once (0: a thread of the "
        "daemon's own; -1: no compiling, problems made ready in the loop as before; default: "
        f"a worker a core, at most 4: {DEFAULT_COMPILE_WORKERS} here)",
    )
    p.add_argument(
        "--prepared-problems",
        type=int,
        default=10_000,
        help="problems held decoded and prepared in full (fastest); past this many queued, a "
        "feed is held as its JSON lines and prepared just ahead of its step (about 2 KB a problem)",
    )
    p.add_argument(
        "--no-phase-lock",
        action="store_true",
        help="realtime: do not lock the cycle phase to a lone expert's own timer (where the "
        "sequence says when the observed player answered; docs/serve.md)",
    )
    p.add_argument(
        "--case-log",
        default="cases.jsonl",
        help="JSON-lines case log, appended (default cases.jsonl)",
    )
    _add_lead_in(p)
    _add_watching(p)
    p.add_argument(
        "--as-observed",
        action="store_true",
        help="give each init the side and unum of the observed player of the next queued sequence",
    )
    p.add_argument(
        "--place",
        action="append",
        default=[],
        metavar="SIDE:UNUM",
        help="give the next init this side (l or r) and unum; repeat for several",
    )
    p.add_argument("--sequences", nargs="*", default=[], help="sequence files to queue at start")
    p.add_argument("--log-format", choices=["console", "json"], default="console")
    p.add_argument("--log-level", default="info")
    add_control_args(p, udp_port=False)


def _add_lead_in(p) -> None:
    p.add_argument(
        "--lead-in",
        type=_cycles,
        default=5,
        metavar="N",
        help="cycles at time 0 before kick-off shown to a new client before a first sequence "
        "that opens mid-game, as rcssserver shows them before its kick-off (default 5; 0: "
        "none; docs/serve.md)",
    )


def _add_watching(p) -> None:
    """The options of what people watch: game logs, the monitors' followed expert."""
    p.add_argument(
        "--game-log",
        default=None,
        metavar="DIR",
        help="write a game log (.rcg) an expert into DIR as the case log grows, for "
        "rcssmonitor (docs/gamelog.md)",
    )
    p.add_argument("--game-log-version", type=int, choices=(5, 6), default=6)
    p.add_argument(
        "--monitor-follow",
        default=None,
        metavar="TEAM:UNUM",
        help="show connected monitors this expert's presented world (default: the first "
        "expert; the control socket's follow changes it)",
    )


class _Refused(Exception):
    """An option the daemon cannot start with: its message and exit code."""

    def __init__(self, message: str, code: int = 2) -> None:
        super().__init__(message)
        self.code = code


def config_of(args, rcss_words: list[str]):
    """The :class:`~fakeserver.daemon.daemon.ServeConfig` the options say; :class:`_Refused`
    names the first bad one."""
    from ..core.options import OptionError, parse_rcss_options
    from ..daemon.daemon import ServeConfig

    try:
        options = parse_rcss_options(rcss_words)
    except OptionError as exc:
        raise _Refused(str(exc)) from None
    sp = options.server
    clock = args.clock or ("synch" if sp["synch_mode"] else "realtime")
    if bool(sp["synch_mode"]) != (clock == "synch"):
        # the agents are told the clock they get: server_param's synch_mode follows --clock
        # (an agent such as helios-base answers (think) only when it says synch mode)
        options = parse_rcss_options([*rcss_words, f"server::synch_mode={str(clock == 'synch').lower()}"])
        sp = options.server
    if args.time_scale <= 0:
        raise _Refused("--time-scale must be positive")
    if not 0 <= args.synch_spin <= 100:
        raise _Refused("--synch-spin must be between 0 and 100 ms")
    if not -1 <= args.compile_workers <= 64:
        raise _Refused("--compile-workers must be between -1 (no compiling) and 64")
    place = []
    for p in args.place:
        side, _, unum = p.partition(":")
        if side not in ("l", "r") or not unum.isdigit() or not 1 <= int(unum) <= 11:
            raise _Refused(f"--place wants SIDE:UNUM such as l:7, got {p!r}")
        place.append((side, int(unum)))
    if args.game_log is not None:
        try:  # said now, before anything listens
            Path(args.game_log).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _Refused(f"--game-log {args.game_log}: cannot make the folder: "
                           f"{(exc.strerror or str(exc)).lower()}", 1) from None  # fmt: skip
    return ServeConfig(
        host=args.host,
        port=args.port if args.port is not None else sp["port"],
        clock=clock,
        time_scale=args.time_scale,
        case_log=args.case_log,
        options=options,
        as_observed=args.as_observed,
        place=tuple(place),
        synch_spin=args.synch_spin / 1000.0,
        phase_lock=not args.no_phase_lock,
        lead_in=args.lead_in,
        relay_say=args.relay_say,
        prepared_problems=max(0, args.prepared_problems),
        compile_workers=None if args.compile_workers < 0 else args.compile_workers,
        game_log=args.game_log,
        game_log_version=args.game_log_version,
        monitor_follow=_follow(args.monitor_follow),
    )


def _cycles(text: str) -> int:
    return count_arg(text, "a number of cycles")


def _follow(text: str | None) -> tuple[str, int] | None:
    from ..daemon.control import parse_to

    try:
        return parse_to(text)
    except ValueError as exc:
        raise _Refused(f"--monitor-follow wants TEAM:UNUM, got {text!r}") from exc


async def _run(server, args, failed: list) -> None:
    """The sequences checked and queued, and the control socket bound, before the UDP port
    opens (a bad file or a busy port is said before anything listens); then the daemon, its
    control socket and SIGTERM (a shutdown, as the control socket's: running sequences end
    incomplete in the case log, which is flushed and closed)."""
    import contextlib
    import functools
    import os
    import signal

    import trio

    from ..daemon.control import (
        default_control_path,
        handle_request,
        open_control_listeners,
        serve_control,
    )

    try:
        host, port, unix, default = control_address(args, server.config.port)
    except ValueError as exc:
        print(f"fakeserver serve: {exc}", file=sys.stderr)
        failed.append("--control-unix")
        return
    for path in args.sequences:
        reply = await handle_request(server, {"op": "feed", "path": path})
        if not reply["ok"]:
            print(f"fakeserver serve: {reply['error']}", file=sys.stderr)
            failed.append(path)
            return
    # a busy control address is said before the UDP port opens; the default socket of a
    # daemon on a port the system picks (--port 0) is named once that port is known
    later = default and server.config.port == 0
    listeners = None if later else await open_control_listeners(host, port, unix, own_folder=default)
    try:
        async with trio.open_nursery() as nursery:

            async def daemon(task_status=trio.TASK_STATUS_IGNORED):
                await server.serve(task_status=task_status)
                nursery.cancel_scope.cancel()  # shut down: the control socket too

            async def on_signals():
                with trio.open_signal_receiver(signal.SIGTERM) as signals:
                    async for _ in signals:
                        server.shutdown()
                        return

            # the UDP port is bound before the control socket answers: a client told the
            # server is up can init at once
            await nursery.start(daemon)
            nursery.start_soon(on_signals)
            if later:
                unix = default_control_path(server.port)
                listeners = await open_control_listeners(unix=unix, own_folder=True)
            await nursery.start(functools.partial(serve_control, server, listeners=listeners))
    finally:
        if unix and listeners is not None:  # the socket goes with the daemon that made it
            with contextlib.suppress(OSError):
                os.unlink(unix)


def main(args, rcss_words: list[str]) -> int:
    import trio

    from ..daemon.daemon import FakeServer

    configure_logging(args.log_format, args.log_level)
    try:
        server = FakeServer(config_of(args, rcss_words))
    except _Refused as exc:
        print(f"fakeserver serve: {exc}", file=sys.stderr)
        return exc.code
    except OSError as exc:
        print(f"fakeserver serve: {exc}", file=sys.stderr)
        return 1
    failed: list[str] = []
    try:
        trio.run(_run, server, args, failed)
    except KeyboardInterrupt:
        pass
    except BaseException as exc:  # noqa: BLE001 - an OSError inside trio's ExceptionGroup
        os_error = first_os_error(exc)
        if os_error is None:
            raise
        print(f"fakeserver serve: {os_error.strerror or os_error}", file=sys.stderr)
        return 1
    if server.records.lost:
        print(
            f"fakeserver serve: case log {args.case_log}: {server.records.lost} records could "
            f"not be written ({server.records.fault_at_close or 'write failed'})",
            file=sys.stderr,
        )
        return 1
    return 1 if failed else 0


def first_os_error(exc: BaseException) -> OSError | None:
    """The OSError in ``exc`` or in the exception groups around it, or None."""
    if isinstance(exc, OSError):
        return exc
    if isinstance(exc, BaseExceptionGroup):
        for inner in exc.exceptions:
            found = first_os_error(inner)
            if found is not None:
                return found
    return None
