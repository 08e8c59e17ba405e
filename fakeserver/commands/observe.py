"""``fakeserver observe``: record real games through a UDP proxy in front of rcssserver."""

from __future__ import annotations

import sys

from .common import configure_logging

__all__ = ["add_parser", "main"]


def _hostport(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    return host or "127.0.0.1", int(port)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "observe",
        help="record agents playing a real game: a UDP proxy in front of rcssserver",
        description="Point agents at --listen instead of the server's port 6000. Every "
        "datagram both ways is forwarded unchanged and recorded per player as TEAM_SIDE_UNUM "
        ".jsonl and .lsf (gzip by default), the formats `fakeserver import` reads. Ctrl-C or "
        "SIGTERM ends it and prints a summary per player.",
    )
    p.add_argument("--server", default="127.0.0.1:6000", help="the real server, HOST:PORT (default 127.0.0.1:6000)")
    p.add_argument("--listen", default="127.0.0.1:6100", help="where agents send their init (default 127.0.0.1:6100)")
    p.add_argument("-o", "--output", default="traces", help="folder for the recordings (default traces/)")
    p.add_argument("--only", action="append", default=[], metavar="TEAM:UNUM",
                   help="record only this player (or TEAM: a whole team); repeatable. Others are forwarded, not recorded")
    p.add_argument("--no-gzip", action="store_true", help="write plain .jsonl and .lsf")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--log-format", choices=["console", "json"], default="console")


def main(args, rcss_words: list[str]) -> int:
    from ..daemon.observe import ObserveProxy, Only, parse_only

    configure_logging(args.log_format)
    try:
        server, listen = _hostport(args.server), _hostport(args.listen)
        only = Only(parse_only(o) for o in args.only)
    except ValueError as exc:
        print(f"fakeserver observe: {exc}", file=sys.stderr)
        return 2
    try:
        proxy = ObserveProxy(
            server, listen, args.output, only=only, compress=not args.no_gzip, log_format=args.log_format
        )
    except OSError as exc:
        print(f"fakeserver observe: cannot listen on {args.listen}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    proxy.install_signals()
    host, port = proxy.address()
    print(f"observe: agents to {host}:{port}, server {server[0]}:{server[1]}, recording to {args.output}/",
          file=sys.stderr, flush=True)
    summary = proxy.serve(args.duration)
    print_summary(summary)
    print(f"wrote {args.output}/summary.json ({proxy.forwarded} datagrams forwarded, {proxy.send_errors} not sent)")
    return 0


def print_summary(summary: list[dict]) -> None:
    if not summary:
        print("no player recorded")
        return
    print(f"{'player':<24} {'cycles':>7} {'sense_body':>10} {'see':>6} {'hear':>6}  body commands")
    for s in summary:
        acts = ", ".join(f"{k} {v}" for k, v in s["body_commands"].items()) or "-"
        print(f"{s['player']:<24} {s['cycles']:>7} {s['sense_body']:>10} {s['see']:>6} {s['hear']:>6}  {acts}")
