"""The daemon over real loopback UDP: scripted agents, sequences fed over the control socket,
cases logged. Every loop is bounded in count and time."""

from __future__ import annotations

import json

import pytest
import trio

from fakeserver.core.options import parse_rcss_options
from fakeserver.daemon.control import ControlClient, handle_request, serve_control
from fakeserver.daemon.daemon import FakeServer, ServeConfig
from fakeserver.protocol import ChangeView, Hear, See, SenseBody
from sequences.cases.seqfile import sequence_to_lines, write_sequences

from helpers import ScriptedAgent, numbered_sequence


async def _start(nursery, tmp_path, clock="realtime", time_scale=10.0, **kw):
    """A daemon in this event loop. The tests that take ``autojump_clock`` run it on trio's
    virtual clock (no spin before boundaries, ``spin=0``): their cycles are exact whatever
    the machine's load, and the agents' datagrams on loopback arrive before time moves."""
    kw.setdefault("spin", 0)
    config = ServeConfig(
        port=0, clock=clock, time_scale=time_scale, case_log=str(tmp_path / "cases.jsonl"), **kw
    )
    server = FakeServer(config)
    port = await nursery.start(server.serve)
    return server, port


def _cases(tmp_path):
    path = tmp_path / "cases.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.parametrize("clock", ["realtime", "synch"])
async def test_fifty_problems_give_fifty_cases(tmp_path, clock, autojump_clock):
    async with trio.open_nursery() as nursery:
        # 20 ms cycles in realtime, on the virtual clock: every answer lands in its own cycle
        server, port = await _start(nursery, tmp_path, clock=clock, time_scale=5.0)
        agent = ScriptedAgent(port)
        reply = await agent.connect()
        assert (reply.side, reply.unum, reply.play_mode) == ("l", 1, "before_kick_off")
        assert agent.server_addr[1] != port  # replies come from a dedicated port
        await agent.sock.sendto(agent.conn.send(ChangeView("narrow")), agent.server_addr)
        seq = numbered_sequence(50)
        fed = await handle_request(server, {"op": "feed", "sequence": list(sequence_to_lines(seq))})
        assert fed["ok"], fed
        nursery.start_soon(agent.run, 20.0)
        done = await server.wait("seq-1", timeout=20)
        assert done["ok"] and done["feeds"][0]["state"] == "done"
        nursery.cancel_scope.cancel()
    cases = [c for c in _cases(tmp_path) if c["kind"] == "case"]
    assert len(cases) == 50
    assert [c["step"] for c in cases] == list(range(50))
    assert [c["time"] for c in cases] == [1000 + i for i in range(50)]
    cycles = [c["cycle"] for c in cases]
    assert cycles == sorted(cycles) and len(set(cycles)) == 50
    # the agent dashed the ball's distance: the answer it had to give
    assert [c["action"] for c in cases] == [
        {"name": "dash", "args": [float(i + 1)]} for i in range(50)
    ]
    assert cycles[0] == 1  # the first problem is the first cycle after before_kick_off
    assert all(
        c["client"] == {"team": "Stub", "side": "l", "unum": 1, "version": 19, "id": 1, "seat": 1}
        for c in cases
    )
    end = [c for c in _cases(tmp_path) if c["kind"] == "sequence_end"]
    assert end and end[0]["complete"] and end[0]["presented"] == 50
    # the wire time only ever increased, and the play mode was announced once
    assert agent.times == sorted(agent.times)
    referee = [e for e in agent.events if isinstance(e, Hear) and e.sender == "referee"]
    assert [h.message for h in referee] == ["play_on"]
    agent.close()


async def test_synch_mode_without_epoll_reads_each_client_in_its_own_task(tmp_path, monkeypatch):
    """Where the system has no epoll, synch mode reads each client's socket in a task of its
    own, as in real time: the same fifty cases."""
    import select

    monkeypatch.delattr(select, "epoll")
    await test_fifty_problems_give_fifty_cases(tmp_path, "synch", None)


async def test_idle_client_gets_the_initial_place_scene(tmp_path, autojump_clock):
    async with trio.open_nursery() as nursery:
        _server, port = await _start(nursery, tmp_path, time_scale=10.0)
        agent = ScriptedAgent(port, version=13)
        await agent.connect()
        nursery.start_soon(agent.run, 1.0)
        await trio.sleep(0.6)
        nursery.cancel_scope.cancel()
    sees = [e for e in agent.events if isinstance(e, See)]
    bodies = [e for e in agent.events if isinstance(e, SenseBody)]
    assert len(bodies) >= 30 and len(sees) >= 15
    assert all(e.time == 0 for e in sees + bodies)  # before kick-off the time stays 0
    names = [o.name.short for o in sees[0].objects]
    assert names[:3] == ["f r t", "f g r b", "g r"]  # as rcssserver shows (s1_init_v13)
    assert bodies[0].capacity == 130600.0 and bodies[0].foul_charged is None  # the v13 layout
    agent.close()


async def test_a_vanished_client_leaves_an_incomplete_sequence_and_others_go_on(tmp_path, autojump_clock):
    async with trio.open_nursery() as nursery:
        server, port = await _start(nursery, tmp_path, time_scale=10.0)
        a, b = ScriptedAgent(port, team="A"), ScriptedAgent(port, team="B")
        await a.connect()
        await b.connect()
        for agent in (a, b):
            await agent.sock.sendto(agent.conn.send(ChangeView("narrow")), agent.server_addr)
        await handle_request(
            server,
            {
                "op": "feed",
                # long enough that the virtual clock cannot run it out while the kernel's
                # port-unreachable is still on its way (deferred to ksoftirqd under load)
                "sequence": list(sequence_to_lines(numbered_sequence(2000, "sa"))),
                "to": "A:1",
            },
        )
        await handle_request(
            server,
            {
                "op": "feed",
                "sequence": list(sequence_to_lines(numbered_sequence(40, "sb"))),
                "to": "B:1",
            },
        )
        nursery.start_soon(b.run, 20.0)
        a_scope = trio.CancelScope()

        async def run_a():
            with a_scope:
                await a.run(20.0)

        nursery.start_soon(run_a)
        with trio.fail_after(20):  # until a has answered five of its problems
            while server.core.feed_summaries("sa")[0]["presented"] < 5:
                await trio.sleep(0.01)
        a_scope.cancel()
        a.close()  # the agent process is gone: its port is closed
        done_b = await server.wait("sb", timeout=20)
        done_a = await server.wait("sa", timeout=60)
        nursery.cancel_scope.cancel()
    assert done_b["feeds"][0]["state"] == "done"
    assert done_a["feeds"][0]["state"] == "incomplete"
    cases = _cases(tmp_path)
    kept = [c for c in cases if c["kind"] == "case" and c["sequence"] == "sa"]
    assert 5 <= len(kept) < 2000  # what it answered before it vanished, and no more
    ends = {c["sequence"]: c for c in cases if c["kind"] == "sequence_end"}
    assert ends["sa"]["complete"] is False and ends["sb"]["complete"] is True
    b.close()


async def test_twenty_two_clients_each_with_its_own_sequence(tmp_path, autojump_clock):
    async with trio.open_nursery() as nursery:
        server, port = await _start(nursery, tmp_path, time_scale=5.0)
        agents = []
        for team in ("A", "B"):
            for _ in range(11):
                agent = ScriptedAgent(port, team=team)
                await agent.connect()
                await agent.sock.sendto(agent.conn.send(ChangeView("narrow")), agent.server_addr)
                agents.append(agent)
        assert sorted((a.init_reply.side, a.init_reply.unum) for a in agents) == sorted(
            [("l", u) for u in range(1, 12)] + [("r", u) for u in range(1, 12)]
        )
        for a in agents:
            seq = numbered_sequence(20, f"s-{a.team}-{a.init_reply.unum}")
            await handle_request(
                server,
                {
                    "op": "feed",
                    "sequence": list(sequence_to_lines(seq)),
                    "to": f"{a.team}:{a.init_reply.unum}",
                },
            )
            nursery.start_soon(a.run, 30.0)
        done = await server.wait(timeout=30)
        nursery.cancel_scope.cancel()
    assert done["ok"] and all(f["state"] == "done" for f in done["feeds"])
    cases = [c for c in _cases(tmp_path) if c["kind"] == "case"]
    assert len(cases) == 22 * 20
    by_seq = {}
    for c in cases:
        by_seq.setdefault(c["sequence"], []).append(c)
        assert c["sequence"] == f"s-{c['client']['team']}-{c['client']['unum']}"
    assert len(by_seq) == 22
    for a in agents:
        a.close()


async def test_control_socket_feed_status_wait_and_errors(tmp_path):
    path = tmp_path / "seq.jsonl"
    write_sequences(path, [numbered_sequence(5, "ctl")])
    bad = tmp_path / "bad.jsonl"
    lines = list(sequence_to_lines(numbered_sequence(3, "bad")))
    lines[2] = lines[2].replace('"dist":2.0', '"dist":"far"')
    bad.write_text("\n".join(lines) + "\n")
    async with trio.open_nursery() as nursery:
        server, port = await _start(nursery, tmp_path, clock="synch")
        cport = await nursery.start(serve_control, server, "127.0.0.1", 0)

        def talk():
            with ControlClient("127.0.0.1", cport) as c:
                out = {"bad_file": c.request({"op": "feed", "path": str(bad)})}
                out["no_file"] = c.request({"op": "feed", "path": str(tmp_path / "none.jsonl")})
                out["bad_to"] = c.request({"op": "feed", "path": str(path), "to": "nobody"})
                out["bad_op"] = c.request({"op": "dance"})
                out["status0"] = c.request({"op": "status"})
                out["feed"] = c.request({"op": "feed", "path": str(path)})
                out["wait_unknown"] = c.request({"op": "wait", "sequence": "nope"})
                return out

        out = await trio.to_thread.run_sync(talk)
        assert out["bad_file"]["ok"] is False
        assert f"{bad}:3: problems[1].see[1].dist: expected a number" in out["bad_file"]["error"]
        assert out["no_file"]["ok"] is False and "cannot read" in out["no_file"]["error"]
        assert out["bad_to"]["ok"] is False and "TEAM:UNUM" in out["bad_to"]["error"]
        assert out["bad_op"]["ok"] is False and "unknown op" in out["bad_op"]["error"]
        assert out["status0"]["feeds"] == []  # the bad requests changed nothing
        assert out["feed"]["ok"] and out["feed"]["fed"][0]["problems"] == 5
        assert out["wait_unknown"]["ok"] is False
        agent = ScriptedAgent(port)
        await agent.connect()
        nursery.start_soon(agent.run, 10.0)
        done = await server.wait("ctl", timeout=10)
        assert done["feeds"][0]["state"] == "done"
        st = server.status()
        assert st["clients"][0]["team"] == "Stub" and st["presented"] == 5
        nursery.cancel_scope.cancel()
    agent.close()


async def test_rcss_options_reach_the_wire(tmp_path):
    options = parse_rcss_options(["server::goal_width=20", "player::player_types=7"])
    async with trio.open_nursery() as nursery:
        _server, port = await _start(nursery, tmp_path, options=options)
        agent = ScriptedAgent(port, version=9)
        await agent.connect()
        msgs = []
        with trio.move_on_after(2):
            while len(msgs) < 9:
                data, _ = await agent.sock.recvfrom(65536)
                msgs.append(agent.conn.receive_datagram(data))
        nursery.cancel_scope.cancel()
    from fakeserver.protocol import PlayerTypeMessage, ServerParamMessage

    assert msgs[0].params["goal_width"] == 20.0 and isinstance(msgs[0], ServerParamMessage)
    assert sum(isinstance(m, PlayerTypeMessage) for m in msgs) == 7  # UvA Trilearn's 7 slots
    agent.close()


def test_conf_files_and_includes(tmp_path):
    conf = tmp_path / "server.conf"
    conf.write_text("# a server.conf\nserver::synch_mode = true\nport : 6100\n// comment\n")
    top = tmp_path / "my.conf"
    top.write_text(f"include = {conf}\nplayer::player_types = 7\n")
    options = parse_rcss_options([f"include={top}", "server::goal_width=20"])
    assert options.server["synch_mode"] is True and options.server["port"] == 6100
    assert options.player["player_types"] == 7 and options.server["goal_width"] == 20.0
    from fakeserver.core.options import OptionError

    bad = tmp_path / "bad.conf"
    bad.write_text("server::no_such_thing = 1\n")
    with pytest.raises(OptionError, match=rf"{bad}:1: unknown option server::no_such_thing"):
        parse_rcss_options([f"include={bad}"])
    with pytest.raises(OptionError, match="not an integer"):
        parse_rcss_options(["server::port=abc"])


async def test_as_observed_places_every_expert_as_an_observed_player(tmp_path):
    """Several experts may stand at one observed place, each in a game of its own: an init
    goes to a place nobody stands at first, then where the most queued feeds wait for each
    expert already there (the place fed first among equals); with nothing queued,
    rcssserver's order."""
    async with trio.open_nursery() as nursery:
        server, port = await _start(nursery, tmp_path, as_observed=True)
        server.pause()  # nothing starts while they connect: the queue decides alone
        for name, unum in (("a", 7), ("b", 7), ("c", 9)):
            seq = numbered_sequence(3, name, team="HELIOS_base", side="l", unum=unum)
            await handle_request(server, {"op": "feed", "sequence": list(sequence_to_lines(seq))})
        agents = [ScriptedAgent(port, team="HELIOS_base") for _ in range(3)]
        replies = [await a.connect() for a in agents]
        nursery.cancel_scope.cancel()
    # 7 and 9 wait for an expert (7 has more); then 7's two for one beat 9's one for one
    assert [(r.side, r.unum) for r in replies] == [("l", 7), ("l", 9), ("l", 7)]
    for a in agents:
        a.close()
    async with trio.open_nursery() as nursery:
        (tmp_path / "empty").mkdir()
        _server, port = await _start(nursery, tmp_path / "empty", as_observed=True)
        first, second = ScriptedAgent(port, team="X"), ScriptedAgent(port, team="X")
        replies = [await first.connect(), await second.connect()]
        nursery.cancel_scope.cancel()
    assert [r.unum for r in replies] == [1, 2]  # nothing queued: connection order
    first.close()
    second.close()


async def test_as_observed_a_restarted_expert_takes_the_observed_place_again(tmp_path):
    """An expert that left (bye, or its process died) and is started again is placed as the
    observed player again, where rcssserver's own order would refuse the unum."""
    async with trio.open_nursery() as nursery:
        server, port = await _start(nursery, tmp_path, as_observed=True)
        for k in range(2):
            seq = numbered_sequence(3, f"obs{k}", team="HELIOS_base", side="l", unum=7)
            await handle_request(server, {"op": "feed", "sequence": list(sequence_to_lines(seq))})
        first = ScriptedAgent(port, team="HELIOS_base")
        reply = await first.connect()
        await first.sock.sendto(b"(bye)\0", first.server_addr)
        with trio.fail_after(5):
            while any(c["state"] != "gone" for c in server.status()["clients"]):
                await trio.sleep(0.01)
        again = ScriptedAgent(port, team="HELIOS_base")
        reply2 = await again.connect()
        nursery.cancel_scope.cancel()
    assert (reply.side, reply.unum) == (reply2.side, reply2.unum) == ("l", 7)
    first.close()
    again.close()


async def test_place_gives_the_chosen_side_and_unum(tmp_path):
    async with trio.open_nursery() as nursery:
        _server, port = await _start(nursery, tmp_path, place=(("r", 9),))
        agent = ScriptedAgent(port, team="X")
        reply = await agent.connect()
        nursery.cancel_scope.cancel()
    assert (reply.side, reply.unum) == ("r", 9)
    agent.close()


async def test_unix_control_socket(tmp_path):
    path = str(tmp_path / "ctl.sock")
    async with trio.open_nursery() as nursery:
        server, _port = await _start(nursery, tmp_path)
        await nursery.start(serve_control, server, "127.0.0.1", 0, path)

        def talk():
            with ControlClient(unix=path) as c:
                return (
                    c.request({"op": "status"}),
                    c.request({"op": "pause"}),
                    c.request({"op": "resume"}),
                )

        status, paused, resumed = await trio.to_thread.run_sync(talk)
        nursery.cancel_scope.cancel()
    assert status["ok"] and status["clients"] == []
    assert paused["paused"] is True and resumed["paused"] is False


async def test_kick_counts_only_when_the_ball_is_kickable(tmp_path):
    from fakeserver.protocol import Done, Kick, SenseBody, Think
    from sequences.cases.problem import Problem, Sequence, SequenceHeader
    from sequences.cases.scene import BodySense, Scene, SeenObject

    def problem(d):
        return Problem(
            Scene((SeenObject("ball", dist=d, dir=0.0),), BodySense(capacity=130600.0)),
            1,
            "play_on",
        )

    seq = Sequence(
        SequenceHeader("kicks"), tuple(problem(d) for d in (0.5, 0.5, 5.0, 5.0, 0.5, 0.5))
    )
    async with trio.open_nursery() as nursery:
        server, port = await _start(nursery, tmp_path, clock="synch")
        agent = ScriptedAgent(port)
        await agent.connect()
        await handle_request(server, {"op": "feed", "sequence": list(sequence_to_lines(seq))})
        kicks = []
        with trio.move_on_after(10):
            while True:
                data, addr = await agent.sock.recvfrom(65536)
                event = agent.conn.receive_datagram(data)
                if isinstance(event, SenseBody) and event.time > 0:
                    kicks.append(event.kick)
                if isinstance(event, Think):  # a kick every cycle, then (done)
                    await agent.sock.sendto(agent.conn.send(Kick(50.0, 0.0)), addr)
                    await agent.sock.sendto(agent.conn.send(Done()), addr)
                if len(kicks) >= 7:
                    break
        nursery.cancel_scope.cancel()
    agent.close()
    # sense_body k reports the kicks of cycles before it: counted at 0.5 m, not at 5 m
    assert kicks[:7] == [0, 1, 2, 2, 2, 3, 4]


_ANSWER_AT_ONCE = r"""
import socket, sys, time
port, seconds = int(sys.argv[1]), float(sys.argv[2])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
s.sendto(b"(init Fast (version 19))\0", ("127.0.0.1", port))
s.settimeout(5)
data, addr = s.recvfrom(65536)
s.connect(addr)
s.settimeout(0.5)
end = time.monotonic() + seconds
while time.monotonic() < end:
    try:
        data = s.recv(65536)
    except (socket.timeout, OSError):
        continue
    if data.startswith(b"(think)"):
        s.send(b"(dash 50)\0")
        s.send(b"(done)\0")
"""


async def test_the_synch_spin_still_serves_the_control_socket(tmp_path):
    """With an agent in another process that answers every (think) at once, the clock reads
    its socket without yielding (the synch spin); the control socket must still be served
    while the sequence runs, not only after it."""
    import subprocess
    import sys

    async with trio.open_nursery() as nursery:
        server, port = await _start(nursery, tmp_path, clock="synch", synch_spin=0.005)
        cport = await nursery.start(serve_control, server, "127.0.0.1", 0)
        agent = subprocess.Popen([sys.executable, "-c", _ANSWER_AT_ONCE, str(port), "30"])
        try:
            with trio.fail_after(10):
                while not server.status()["clients"]:
                    await trio.sleep(0.01)
            n = 3000
            seq = numbered_sequence(n, "long")
            fed = await handle_request(
                server, {"op": "feed", "sequence": list(sequence_to_lines(seq))}
            )
            assert fed["ok"], fed

            def poll():
                seen = []
                with ControlClient("127.0.0.1", cport) as c:
                    for _ in range(2000):  # bounded: at most 2000 requests
                        st = c.request({"op": "status"})
                        seen.append(st["presented"])
                        if st["presented"] >= n:
                            break
                return seen

            seen = await trio.to_thread.run_sync(poll)
            assert any(0 < p < n for p in seen), seen[-5:]  # answered while it ran
            done = await server.wait("long", timeout=60)
            assert done["feeds"][0]["state"] == "done"
        finally:
            agent.kill()
            agent.wait(timeout=10)
            nursery.cancel_scope.cancel()
    cases = [c for c in _cases(tmp_path) if c["kind"] == "case"]
    assert len(cases) == 3000 and [c["step"] for c in cases] == list(range(3000))
    assert all(c["action"]["name"] == "dash" for c in cases)
