"""Helpers for tests that run the daemon: sequences made on the spot, and a scripted agent on
real UDP built on the codec."""

from __future__ import annotations

import attrs
import trio

from fakeserver.protocol import (
    ChangeView,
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
from sequences.cases.problem import Action, Problem, Sequence, SequenceHeader
from sequences.cases.scene import BodySense, Scene, SeenObject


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


async def fuzz_daemon(
    case_log, n: int, seed: int = 0, time_scale: float = 5.0, problems=200, rate=3000.0,
    virtual: bool = False,
):
    """A running daemon under fire: a well-behaved agent answers a sequence of ``problems``
    while hostile clients (``expert_adapters.fuzz``) send ``n`` datagrams, half to the init
    port and half from an initialised client to its dedicated port (re-initialised when a
    datagram of it said bye), ``rate`` a second (they share the daemon's event loop here, so
    a rate a separate process could reach would starve the agent instead of testing the
    daemon; ``virtual``: the event loop runs on trio's virtual clock, so that the agent's
    answers land in their cycles whatever the machine's load). Returns what a test or a
    benchmark checks: whether the daemon
    was still serving, the well-behaved agent's cases, and the case log's lines."""
    import contextlib
    import json as _json
    import random
    import time as _time

    from expert_adapters.fuzz import datagrams
    from fakeserver.daemon.control import handle_request
    from fakeserver.daemon.daemon import FakeServer, ServeConfig
    from sequences.cases.seqfile import sequence_to_lines

    spin = {"spin": 0} if virtual else {}
    server = FakeServer(ServeConfig(port=0, time_scale=time_scale, case_log=str(case_log), **spin))
    rng = random.Random(seed)
    hostile = datagrams(rng)
    sent = 0
    started = _time.perf_counter()
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        agent = ScriptedAgent(port, team="Good")
        await agent.connect()
        # a see every cycle (synch-see, narrow), so it answers every problem
        await agent.sock.sendto(agent.conn.send(ChangeView("narrow")), agent.server_addr)
        seq = numbered_sequence(problems + 1, "good")
        # the first problem is a warm-up: the agent's answer to the idle scene before it may
        # land in its cycle; the ``problems`` targets after it are scored
        seq = attrs.evolve(
            seq, problems=(attrs.evolve(seq.problems[0], role="context"), *seq.problems[1:])
        )
        await handle_request(server, {"op": "feed", "sequence": list(sequence_to_lines(seq)), "to": "Good:1"})
        nursery.start_soon(agent.run, 600.0)
        init_sock = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
        await init_sock.bind(("127.0.0.1", 0))
        mine = None
        inits = 0
        while sent < n:
            if mine is None:  # (again, once the daemon closed the last one: a bye, a reconnect)
                inits += 1
                s = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
                await s.bind(("127.0.0.1", 0))
                await s.sendto(b"(init TeamF (version 19))\0", ("127.0.0.1", port))
                with trio.move_on_after(1.0):
                    _data, addr = await s.recvfrom(65536)
                    mine = (s, addr)
                if mine is None or mine[0] is not s:
                    mine = (s, ("127.0.0.1", port))
            for _ in range(10):
                data = next(hostile)
                if sent % 2:
                    with contextlib.suppress(OSError):  # over the socket's limit: refused
                        await init_sock.sendto(data, ("127.0.0.1", port))
                else:
                    try:
                        await mine[0].sendto(data, mine[1])
                    except ConnectionRefusedError:  # the daemon closed this client
                        mine[0].close()
                        mine = None
                    except OSError:
                        pass  # over the socket's limit: refused
                sent += 1
                if mine is None:
                    break
            await trio.sleep(10 / rate)
        fuzz_seconds = _time.perf_counter() - started
        with trio.move_on_after(problems * 0.1 / time_scale * 3 + 10):
            await server.wait("good")
        alive = not server._nursery.cancel_scope.cancel_called
        status = server.status()
        nursery.cancel_scope.cancel()
    agent.close()
    init_sock.close()
    if mine is not None:
        mine[0].close()
    lines = case_log.read_text(encoding="utf-8").splitlines()
    records = []
    bad_lines = 0
    for line in lines:
        try:
            records.append(_json.loads(line))
        except ValueError:
            bad_lines += 1
    good = [
        r
        for r in records
        if r.get("kind") == "case" and r["client"]["team"] == "Good" and r["role"] == "target"
    ]
    return {
        "sent": sent,
        "hostile_inits": inits,
        "fuzz_seconds": fuzz_seconds,
        "alive": alive and status["ok"],
        "good_cases": good,
        "good_feed": next(f for f in status["feeds"] if f["sequence"] == "good"),
        "lines": len(lines),
        "bad_lines": bad_lines,
        "longest_line": max((len(x) for x in lines), default=0),
    }
