"""``fakeserver status``: what a running server is doing."""

from __future__ import annotations

import json

from .common import add_control_args, control_client

__all__ = ["add_parser", "main"]


def add_parser(sub) -> None:
    p = sub.add_parser("status", help="what a running server is doing")
    p.add_argument("--json", action="store_true")
    add_control_args(p)


def main(args, rcss_words: list[str]) -> int:
    client = control_client(args)
    if client is None:
        return 1
    with client:
        st = client.request({"op": "status"})
    if args.json:
        print(json.dumps(st, indent=2))
        return 0
    print(
        f"port {st['port']}  clock {st['clock']}  cycle {st['cycle']}  time {st['time']}  "
        f"presented {st['presented']}  cases {st['cases']}{'  PAUSED' if st['paused'] else ''}"
    )
    log = st.get("case_log") or {}
    if log.get("fault"):
        print(f"  {log['message']} (presentation held until it can write again)")
    for c in st["clients"]:
        seq = f"{c['sequence']} step {c['step']}" if c["sequence"] else "-"
        print(
            f"  client {c['client']}: {c['team']} {c['side']} {c['unum']} v{c['version']} "
            f"{c['state']:9s} {seq}  silent {c['silent_cycles']}"
        )
    for f in st["feeds"]:
        print(
            f"  feed {f['feed']}: {f['sequence']} {f['state']} {f['presented']}/{f['problems']}"
            f" to {f['to'] or 'any'}"
        )
    return 0
