"""What the subcommands share: logging, the control socket's client, reading a case base."""

from __future__ import annotations

import argparse
import os
import sys

from ..daemon.logs import configure_logging

__all__ = ["usable_cores", "configure_logging", "add_control_args", "control_client", "load_casebase", "add_method_arg", "connector_for", "parse_env", "check_sequence_files"]


def usable_cores() -> int:
    """The cores this process may run on (its affinity: fewer than the machine's under
    ``taskset`` or a container's cpuset), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # (not on every platform)
        return max(1, os.cpu_count() or 1)



def count_arg(text: str, what: str) -> int:
    """A whole number 0 or more for an option (argparse names the option in its error)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected {what} (0 or more), not {text!r}")
    return value


def add_control_args(p: argparse.ArgumentParser, udp_port: bool = True) -> None:
    """The control socket's options: by default a Unix socket only this user can open,
    named by the daemon's UDP port; TCP on request."""
    if udp_port:  # serve has its own --port
        p.add_argument("--port", type=int, default=6000,
                       help="the daemon's UDP init port, whose control socket is asked (default 6000)")  # fmt: skip
    p.add_argument(
        "--control-unix",
        metavar="PATH",
        default=None,
        help="the control socket's path (a Unix socket, mode 0600; default "
        "$XDG_RUNTIME_DIR/rcss-fakeserver/PORT.sock, else /tmp/rcss-fakeserver-UID/PORT.sock)",
    )
    p.add_argument("--control-port", type=int, default=None,
                   help="the control socket on TCP at this port instead (any local user can connect)")  # fmt: skip
    p.add_argument("--control-host", default=None,
                   help="the control socket on TCP at this address (default 127.0.0.1; port 6010)")  # fmt: skip


def control_address(args, udp_port: int) -> tuple[str | None, int | None, str | None, bool]:
    """(host, port, unix path, the path is the default) of the control socket the options
    name; ValueError where they name both kinds."""
    from ..daemon.control import default_control_path

    tcp = args.control_port is not None or args.control_host is not None
    if tcp and args.control_unix:
        raise ValueError("give --control-unix or --control-port/--control-host, not both")
    if tcp:
        return args.control_host, args.control_port, None, False
    if args.control_unix:
        return None, None, args.control_unix, False
    return None, None, default_control_path(udp_port), True


def control_where(host, port, unix) -> str:
    from ..daemon.control import DEFAULT_CONTROL_PORT

    return unix or f"{host or '127.0.0.1'}:{port or DEFAULT_CONTROL_PORT}"


def control_client(args):
    """A client of the running server's control socket, or None (said on stderr)."""
    from ..daemon.control import ControlClient

    try:
        host, port, unix, _ = control_address(args, args.port)
    except ValueError as exc:
        print(f"fakeserver: {exc}", file=sys.stderr)
        return None
    try:
        return ControlClient(host, port, unix)
    except OSError as exc:
        print(
            f"fakeserver: no server on the control socket {control_where(host, port, unix)}: "
            f"{exc.strerror or exc}",
            file=sys.stderr,
        )
        return None


def load_casebase(path):
    """The case base at ``path`` (a store mapped, or JSON lines through the store cached
    beside them), or None (the error said on stderr)."""
    from sequences.cases.seqfile import SequenceFileError
    from sequences.store.opening import load_casebase

    try:
        return load_casebase(path)
    except SequenceFileError as exc:
        print(f"fakeserver: {exc}", file=sys.stderr)
        return None


def check_sequence_files(paths) -> int:
    """Every sequence file read and checked (gzip or not; lines kept, not decoded), before
    anything is started on them: the first bad one raises the
    :class:`~sequences.cases.seqfile.SequenceFileError` that names its file, line and field.
    Returns the problems they hold."""
    from sequences.cases.seqfile import SequenceFileError, read_sequences

    total = 0
    for path in paths:
        seqs = read_sequences(path, compact=True)
        if not seqs:
            raise SequenceFileError(str(path), 0, "file", "no sequence in it")
        total += sum(len(s) for s in seqs)
    return total


def add_method_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--method",
        choices=["stimulus", "world", "runin"],
        default="stimulus",
        help="connecting problems by Algorithm 1 on the stimuli (the paper's), by walking "
        "the localised world and seeing each step by rcssserver's rules, or by that walk to a "
        "run-in: the target's own world rewound by the game's physics (docs/connectors.md)",
    )


def connector_for(method: str, cb=None):
    """None for Algorithm 1 (``stimulus``); for ``world`` the bridge's world walk (``runin``:
    the walk to a run-in, :mod:`fakeserver.bridge.runin`), rendered
    for the case base's protocol version (its first episode's, else 19), within the limits of
    its observed game's setup (:meth:`sequences.connecting.world.Limits.from_game`)."""
    if method == "stimulus":
        return None
    import functools
    import json

    from sequences.connecting.world import Limits

    from ..bridge.world import connect_world

    episodes = getattr(cb, "episodes", ())
    version = next((e.version for e in episodes if e.version), 19)
    # the limits of the observed game's setup: its first episode's that has one
    first = next((e for e in episodes if e.game), None)
    game = json.loads(first.game) if first is not None else None
    unum = first.unum if first is not None else None
    # the same for every connection of a campaign's alpha: made once, not per gap
    limits = functools.cache(lambda alpha: Limits.from_game(game, unum, alpha))

    if method == "runin":
        from sequences.connecting.runin import Physics

        from ..bridge.runin import connect_runin

        physics = Physics.from_game(game, unum)

        def connector(start, end, alpha, cycles=None):
            return connect_runin(
                start, end, alpha, version=version, limits=limits(alpha), physics=physics, cycles=cycles
            )
    else:

        def connector(start, end, alpha, cycles=None):  # the world walk takes the steps it needs
            return connect_world(start, end, alpha, version=version, limits=limits(alpha))

    connector.method = method  # what the sequences' headers name
    return connector


def parse_env(items: list[str]) -> dict[str, str]:
    """``--env NAME=VALUE`` words as a mapping; ValueError naming the first malformed one."""
    env = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--env wants NAME=VALUE, got {item!r}")
        env[name] = value
    return env
