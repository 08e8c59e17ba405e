"""Helpers for tests that run the daemon: sequences made on the spot, and a scripted agent on
real UDP built on the codec."""

from __future__ import annotations

import trio

from fakeserver.protocol import (
    ClientConnection,
    Dash,
    Done,
    Init,
    InitReply,
    See,
    SenseBody,
    Think,
    Turn,
)
from sequences.problem import Action, Problem, Sequence, SequenceHeader
from sequences.scene import BodySense, Scene, SeenObject


def numbered_sequence(n: int, seq_id: str = "seq-1", **header) -> Sequence:
    """n problems; problem i shows the ball at distance i + 1 and its known answer is
    (dash i+1)."""
    problems = []
    for i in range(n):
        objects = (
            SeenObject("flag", ("c",), dist=10.0, dir=0.0),
            SeenObject("ball", dist=float(i + 1), dir=0.0, dist_chg=0.0, dir_chg=0.0),
        )
        problems.append(
            Problem(
                Scene(objects, BodySense(capacity=130600.0)),
                time=1000 + i,
                play_mode="play_on",
                role="target",
                answer=Action("dash", (float(i + 1),)),
            )
        )
    return Sequence(SequenceHeader(seq_id, **header), tuple(problems))


class ScriptedAgent:
    """A real UDP client: init, then for every see with a ball, (dash BALL_DIST) once per cycle;
    in synch mode, (done) after every (think)."""

    def __init__(self, port: int, team: str = "Stub", version: int = 19, goalie: bool = False):
        self.port = port
        self.conn = ClientConnection(version)
        self.team = team
        self.version = version
        self.goalie = goalie
        self.sock = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
        self.server_addr = None
        self.init_reply: InitReply | None = None
        self.events: list = []
        self.times: list[int] = []
        self.answered_cycle: int | None = None

    async def connect(self):
        await self.sock.bind(("127.0.0.1", 0))
        await self.sock.sendto(
            self.conn.send(Init(self.team, float(self.version), self.goalie)),
            ("127.0.0.1", self.port),
        )
        with trio.fail_after(5):
            data, addr = await self.sock.recvfrom(65536)
        self.server_addr = addr
        self.init_reply = self.conn.receive_datagram(data)
        return self.init_reply

    async def run(self, max_seconds: float = 20.0, stop_after_sees: int | None = None):
        sees = 0
        with trio.move_on_after(max_seconds):
            while True:
                data, addr = await self.sock.recvfrom(65536)
                if addr != self.server_addr:
                    continue
                event = self.conn.receive_datagram(data)
                self.events.append(event)
                if isinstance(event, (See, SenseBody)):
                    self.times.append(event.time)
                if isinstance(event, See):
                    sees += 1
                    ball = [o for o in event.objects if o.kind == "ball"]
                    if ball and self.answered_cycle != event.time:
                        self.answered_cycle = event.time
                        await self.sock.sendto(self.conn.send(Dash(ball[0].dist)), addr)
                    elif not ball and self.answered_cycle != event.time:
                        self.answered_cycle = event.time
                        await self.sock.sendto(self.conn.send(Turn(30.0)), addr)
                    if stop_after_sees is not None and sees >= stop_after_sees:
                        return
                elif isinstance(event, Think):
                    await self.sock.sendto(self.conn.send(Done()), addr)

    def close(self):
        self.sock.close()
