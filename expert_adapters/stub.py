"""A scripted stub agent: a real process speaking UDP to rcssserver or to the fake server.

    python -m expert_adapters.stub --host 127.0.0.1 --port 6000 --team Stub
                                   [--version 19] [--goalie] --policy reactive|memory|see-age
                                   [--act-on see|deadline:MS|timer:MS] [--wait-while-stopped]

It behaves on the wire like a well-behaved agent: it sends its init, reads the parameters,
asks for a narrow view (so that a see comes every cycle in synch-see mode, v18+, or after
``(synch_see)``, which it sends for older versions unless ``--classic-see``), answers with
one body command of its policy (:mod:`expert_adapters.policies`) a cycle, sends ``(done)``
after every ``(think)`` in synch mode, and says ``(bye)`` when the play mode becomes
``time_over`` or after ``--max-seconds``. Built on the project's codec.

When it answers, the behaviours real agents have that a fake server must get right:

* ``--act-on see`` (the default): as soon as a see arrives, once a cycle;
* ``--act-on deadline:MS``: after each sense_body it waits for the cycle's see up to MS ms,
  and acts on it when it comes in time, else at MS on the see it had (as CMUnited-99's
  lineage does: its answers depend on when the see arrives in the cycle);
* ``--act-on timer:MS``: every MS ms from its own clock, on the latest see, whatever arrives
  (as Krislet does: which cycles get an answer is a matter of phase);
* ``--wait-while-stopped``: no body command in a cycle whose sense_body has the time of the
  one before (as ORCA waits while the game clock stands still).

``--policy see-age`` answers ``(turn 1)`` when the see it acts on came in the current cycle
and ``(turn 0)`` otherwise: its answers are the timing of its sees.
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
    SenseBody,
    SynchSee,
    Think,
)
from sequences.cases.problem import Action
from sequences.cases.scene import Scene

from .policies import make_policy

__all__ = ["main"]


def _act_on(text: str) -> tuple[str, float]:
    mode, _, ms = text.partition(":")
    if mode == "see" and not ms:
        return "see", 0.0
    if mode in ("deadline", "timer") and ms:
        try:
            value = float(ms)
        except ValueError:
            value = -1.0
        if value > 0:
            return mode, value / 1000.0
    raise argparse.ArgumentTypeError(f"--act-on takes see, deadline:MS or timer:MS, not {text!r}")


class _SeeAge:
    """``turn 1`` on a see of the current cycle, ``turn 0`` on an older one."""

    def act(self, fresh: bool) -> Action:
        return Action("turn", (1.0 if fresh else 0.0,))


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="expert_adapters.stub", description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=6000)
    ap.add_argument("--team", default="Stub")
    ap.add_argument("--version", type=int, default=19)
    ap.add_argument("--goalie", action="store_true")
    ap.add_argument("--policy", choices=["reactive", "memory", "see-age"], default="reactive")
    ap.add_argument("--act-on", type=_act_on, default=("see", 0.0))
    ap.add_argument("--wait-while-stopped", action="store_true")
    ap.add_argument("--classic-see", action="store_true", help="keep the version's see timing")
    ap.add_argument("--max-seconds", type=float, default=3600.0)
    ap.add_argument(
        "--wedge-after",
        type=int,
        default=None,
        metavar="K",
        help="after K sense_bodies send nothing more, as a wedged agent (for tests of the "
        "engine's --restart-silent); with --wedge-flag only the process that creates it does",
    )
    ap.add_argument("--wedge-flag", default=None, help="a file: the first stub to create it wedges")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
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
    mode, period = args.act_on
    print(
        f"stub: {args.team} {reply.side} {reply.unum} v{args.version} policy {args.policy} "
        f"acts on {mode}" + (f" {period * 1000:g} ms" if period else ""),
        flush=True,
    )
    if args.version < 18 and not args.classic_see:
        sock.sendto(conn.send(SynchSee()), server)
    sock.sendto(conn.send(ChangeView("narrow")), server)
    _Stub(args, conn, sock, server, reply.side, reply.unum).run()
    sock.sendto(conn.send(Bye()), server)
    return 0


def _take_flag(path: str | None) -> bool:
    """Whether this process is the one to wedge: no flag named, or it created the flag."""
    if path is None:
        return True
    try:
        with open(path, "x"):
            return True
    except FileExistsError:
        return False


class _Stub:
    """The stub's play once connected: the latest see, the cycles counted by sense_body,
    the last cycle answered, and when to act in deadline and timer modes."""

    def __init__(self, args, conn: ClientConnection, sock: socket.socket, server, side: str, unum: int):
        self.args, self.conn, self.sock, self.server = args, conn, sock, server
        self.see_age = args.policy == "see-age"
        # it plays the slot the server placed it at (the memory policy's search depends on it)
        self.policy = _SeeAge() if self.see_age else make_policy(args.policy, side, unum)
        self.mode, self.period = args.act_on
        self.scene = Scene(None)  # the latest see
        self.cycle = 0  # sense_bodies so far
        self.see_cycle = -1  # the cycle the latest see came in
        self.answered = -1  # the last cycle answered
        self.times: list[int] = []  # sense_body times, for a stopped clock
        self.deadline: float | None = None  # deadline mode: when to act without a see
        self.next_tick = time.monotonic() + self.period if self.mode == "timer" else None
        self.wedge = args.wedge_after is not None and _take_flag(args.wedge_flag)

    @property
    def fresh_cycle(self) -> bool:
        """Not yet answered this cycle."""
        return self.answered != self.cycle

    @property
    def wedged(self) -> bool:
        """``--wedge-after``: past its cycles (and holding the flag, where one is named)."""
        return self.wedge and self.cycle > self.args.wedge_after

    def act(self) -> None:
        self.answered = self.cycle
        if self.wedged:
            return
        times = self.times
        if self.args.wait_while_stopped and len(times) >= 2 and times[-1] == times[-2]:
            return  # the clock stands still: wait
        fresh = self.see_cycle == self.cycle
        action = self.policy.act(fresh) if self.see_age else self.policy.act(self.scene)
        command = command_of(action)
        if command is not None:  # a policy may choose to do nothing
            self.sock.sendto(self.conn.send(command), self.server)

    def on_event(self, event) -> bool:
        """React to one message; False when the game is over."""
        now = time.monotonic
        t = type(event)
        if t is SenseBody:
            self.cycle += 1
            self.times.append(event.time)
            self.deadline = now() + self.period if self.mode == "deadline" else None
        elif t is See:
            self.scene, self.see_cycle = Scene(seen_objects(event)), self.cycle
            if self.mode == "see" and self.answered != self.cycle:
                self.act()
            elif self.mode == "deadline" and self.deadline is not None and self.fresh_cycle:
                self.deadline = None
                self.act()
        elif t is Think and not self.wedged:
            self.sock.sendto(self.conn.send(Done()), self.server)
        elif t is Hear and event.sender == "referee" and event.message == "time_over":
            return False
        return True

    def run(self) -> None:
        now = time.monotonic
        stop_at = now() + self.args.max_seconds
        sock = self.sock
        while now() < stop_at:
            waits = [0.5]
            if self.deadline is not None:
                waits.append(self.deadline - now())
            if self.next_tick is not None:
                waits.append(self.next_tick - now())
            sock.settimeout(max(0.0005, min(waits)))
            try:
                data, addr = sock.recvfrom(65536)
            except TimeoutError:
                data, addr = None, None
            if data is not None and addr == self.server:
                try:
                    event = self.conn.receive_datagram(data)
                except MessageParseError as exc:
                    print(f"stub: cannot read a datagram: {exc}", file=sys.stderr)
                    event = None
                if not self.on_event(event):
                    return
            if self.deadline is not None and now() >= self.deadline:
                self.deadline = None
                if self.answered != self.cycle:
                    self.act()
            if self.next_tick is not None and now() >= self.next_tick:
                self.next_tick += self.period
                self.act()


if __name__ == "__main__":
    sys.exit(main())
