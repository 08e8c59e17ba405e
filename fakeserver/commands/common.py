"""What the subcommands share: logging, the control socket's client, reading a case base."""

from __future__ import annotations

import argparse
import os
import sys

from ..daemon.logs import configure_logging

__all__ = ["usable_cores", "configure_logging", "add_control_args", "control_client", "load_casebase", "add_method_arg", "parse_env", "check_sequence_files"]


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
        choices=["stimulus", "world", "runin", "closed"],
        default="stimulus",
        help="connecting problems by Algorithm 1 on the stimuli (the paper's), by walking "
        "the localised world and seeing each step by rcssserver's rules, by that walk to a "
        "run-in: the target's own world rewound by the game's physics, or by that run-in "
        "closed-loop: the daemon moves the observer by the expert's own commands (docs/connectors.md)",
    )
    p.add_argument(
        "--loop-target",
        type=float,
        default=None,
        metavar="M",
        help="--method closed: the target after the loop is shown from the observer the expert's "
        "commands moved where it stands within M metres of the recorded one (default: the "
        "target as recorded)",
    )
    p.add_argument(
        "--loop-pull",
        type=float,
        default=None,
        metavar="P",
        help="--method closed: each closed step's observer shown pulled this share (0 to 1) of the "
        "way towards the plan's, rising over the loop, so that it arrives where the target was "
        "recorded (default: where the expert's commands took it)",
    )


def parse_env(items: list[str]) -> dict[str, str]:
    """``--env NAME=VALUE`` words as a mapping; ValueError naming the first malformed one."""
    env = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--env wants NAME=VALUE, got {item!r}")
        env[name] = value
    return env
