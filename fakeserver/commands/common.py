"""What the subcommands share: logging, the control socket's client, reading a case base."""

from __future__ import annotations

import argparse
import sys

from ..daemon.logs import configure_logging

__all__ = ["configure_logging", "add_control_args", "control_client", "load_casebase"]


def add_control_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--control-host", default="127.0.0.1")
    p.add_argument("--control-port", type=int, default=6010)
    p.add_argument("--control-unix", default=None, help="a Unix socket path instead of TCP")


def control_client(args):
    """A client of the running server's control socket, or None (said on stderr)."""
    from ..daemon.control import ControlClient

    try:
        return ControlClient(args.control_host, args.control_port, args.control_unix)
    except OSError as exc:
        where = args.control_unix or f"{args.control_host}:{args.control_port}"
        print(
            f"fakeserver: no server on the control socket {where}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return None


def load_casebase(path):
    """The case base at ``path`` (through its cache), or None (the error said on stderr)."""
    from sequences.cache import load_casebase
    from sequences.seqfile import SequenceFileError

    try:
        return load_casebase(path)
    except SequenceFileError as exc:
        print(f"fakeserver: {exc}", file=sys.stderr)
        return None
