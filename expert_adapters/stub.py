"""A scripted stub agent: a real process speaking UDP to rcssserver or to the fake server.

    python -m expert_adapters.stub --host 127.0.0.1 --port 6000 --team Stub
                                   [--version 19] [--goalie] --policy reactive|memory

It behaves on the wire like a well-behaved agent: it sends its init, reads the parameters,
asks for a narrow view (so that a see comes every cycle in synch-see mode, v18+, or after
``(synch_see)``, which it sends for older versions), answers each cycle's see with one body
command of its policy (:mod:`expert_adapters.policies`), sends ``(done)`` after every
``(think)`` in synch mode, and says ``(bye)`` when the play mode becomes ``time_over`` or after
``--max-seconds``. Built on the project's codec.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time

from fakeserver.bridge.actions import command_of
from fakeserver.bridge.render import seen_objects
from fakeserver.protocol import (
    Bye,
    ChangeView,
    ClientConnection,
    Done,
    Hear,
    Init,
    InitReply,
    MessageParseError,
    See,
    SynchSee,
    Think,
)
from sequences.scene import Scene

from .policies import make_policy

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="expert_adapters.stub", description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=6000)
    ap.add_argument("--team", default="Stub")
    ap.add_argument("--version", type=int, default=19)
    ap.add_argument("--goalie", action="store_true")
    ap.add_argument("--policy", choices=["reactive", "memory"], default="reactive")
    ap.add_argument("--max-seconds", type=float, default=3600.0)
    args = ap.parse_args(argv)

    conn = ClientConnection(args.version)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1" if args.host in ("127.0.0.1", "localhost") else "", 0))
    sock.settimeout(5.0)
    sock.sendto(
        conn.send(Init(args.team, float(args.version), args.goalie)), (args.host, args.port)
    )
    try:
        data, server = sock.recvfrom(65536)
    except TimeoutError:
        print(f"stub: no answer from {args.host}:{args.port}", file=sys.stderr)
        return 1
    reply = conn.receive_datagram(data)
    if not isinstance(reply, InitReply):
        print(f"stub: init refused: {reply}", file=sys.stderr)
        return 1
    policy = make_policy(args.policy, reply.side)
    print(
        f"stub: {args.team} {reply.side} {reply.unum} v{args.version} policy {args.policy}",
        flush=True,
    )
    if args.version < 18:
        sock.sendto(conn.send(SynchSee()), server)
    sock.sendto(conn.send(ChangeView("narrow")), server)
    answered = None
    deadline = time.monotonic() + args.max_seconds
    sock.settimeout(0.5)
    while time.monotonic() < deadline:
        try:
            data, addr = sock.recvfrom(65536)
        except TimeoutError:
            continue
        if addr != server:
            continue
        try:
            event = conn.receive_datagram(data)
        except MessageParseError as exc:
            print(f"stub: cannot read a datagram: {exc}", file=sys.stderr)
            continue
        t = type(event)
        if t is See:
            if event.time != answered or event.time == 0:
                answered = event.time
                action = policy.act(Scene(seen_objects(event)))
                command = command_of(action)
                if command is not None:  # a policy may choose to do nothing
                    sock.sendto(conn.send(command), server)
        elif t is Think:
            sock.sendto(conn.send(Done()), server)
        elif t is Hear and event.sender == "referee" and event.message == "time_over":
            break
    sock.sendto(conn.send(Bye()), server)
    return 0


if __name__ == "__main__":
    sys.exit(main())
