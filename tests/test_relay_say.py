"""``--relay-say``: the say steps of the s2c transcript replayed against the daemon with four
players (v19, v7 and v3 of one team, a v13 of the other), every player's hears compared with
what rcssserver 19 sent each of them.

Before kick-off rcssserver's referee puts a player that moved into the other half anywhere in
its own (``Referee::placePlayersInTheirField``): p19, p7 and p3 did. Those places were drawn at
random, so the test puts them where the recording shows they were (p19 where the others heard
it from: about (-18.3, 3.2); p7 and p3 out of earshot of the later speakers, as they were),
and compares the direction of a hear exactly only where both players stood where no draw put
them."""

from __future__ import annotations

import json
import re

import trio

from fakeserver.core.options import parse_rcss_options
from fakeserver.daemon.daemon import FakeServer, ServeConfig

from paths import TRANSCRIPTS
from transcripts import meta

NAME = "s2c_player_commands"
#: (client, the command it moved with) -> where the recorded run's referee put it
DRAWN = {("p19", "(move (-10 0))"): (-18.3, 3.2), ("p7", "(move 10 0)"): (-30.0, 20.0), ("p3", "(move 10 0)"): (-32.0, 22.0)}
VERSIONS = {"p19": 19, "p7": 7, "p3": 3, "p13": 13}
_DIR = re.compile(r"^\(hear (\d+) (-?\d+) ")


def _recorded():
    """step label -> sorted (client, hear) the real server sent in that step."""
    hears: dict[str, list] = {}
    step = None
    for line in (TRANSCRIPTS / f"{NAME}.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if rec.get("kind") == "note":
            step = rec["text"].removeprefix("STEP ")
        elif rec.get("dir") == "recv" and rec["raw"].startswith("(hear"):
            hears.setdefault(step, []).append((rec["client"], rec["raw"].rstrip("\0")))
    return {k: sorted(v) for k, v in hears.items()}


async def _replay(tmp_path):
    """step label -> (sorted (client, hear), clients whose hear came before their sense_body,
    clients drawn elsewhere by then, clients that got a sense_body in the step's window)."""
    summary = json.loads((TRANSCRIPTS / "s2c_summary.json").read_text())
    options = parse_rcss_options(meta(TRANSCRIPTS / f"{NAME}.jsonl")["server_cmd"][1:])
    server = FakeServer(
        ServeConfig(port=0, options=options, relay_say=True, time_scale=2.0, case_log=str(tmp_path / "c.jsonl"))
    )
    got: dict[str, tuple] = {}
    drawn: set[str] = set()
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        socks: dict = {}
        dedicated: dict = {}
        for step in summary:
            who = step["client"]
            if who == "-":
                continue
            if who not in socks:
                socks[who] = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
                await socks[who].bind(("127.0.0.1", 0))
            data = step["sent"].encode("latin-1") + (b"\0" if step["nul"] else b"")
            target = ("127.0.0.1", port) if step["dest_port"] == "6000" else dedicated.get(who, ("127.0.0.1", port))
            await socks[who].sendto(data, target)
            heard, early = [], set()
            seen_body = {name: False for name in socks}
            end = trio.current_time() + 0.12  # a v8+ hear comes after the next sense_body
            while trio.current_time() < end:
                for name, sock in socks.items():
                    while True:
                        try:
                            reply, addr = sock._sock.recvfrom(65536)
                        except BlockingIOError:
                            break
                        if addr[1] != port:
                            dedicated[name] = addr
                        text = reply.rstrip(b"\0").decode("latin-1")
                        if text.startswith("(sense_body"):
                            seen_body[name] = True
                        elif text.startswith("(hear"):
                            heard.append((name, text))
                            if VERSIONS.get(name, 0) >= 8 and not seen_body[name]:
                                early.add(name)
                await trio.sleep(0.003)
            got[step["label"]] = (sorted(heard), early, set(drawn), {n for n, b in seen_body.items() if b})
            if (who, step["sent"]) in DRAWN:
                cid = next(c.id for c in server.core.live if c.addr == socks[who].getsockname())
                server.core.clients[cid].session.pos = DRAWN[(who, step["sent"])]
                drawn.add(who)
        nursery.cancel_scope.cancel()
    return got


def _masked(text: str) -> str:
    return _DIR.sub(r"(hear \1 DIR ", text)


async def test_say_is_heard_as_rcssserver_relays_it(tmp_path):
    got = await _replay(tmp_path)
    want = _recorded()
    say_steps = [label for label in want if ": say" in label]
    assert len(say_steps) == 6  # v19 three times, v7, v3, v13
    for label in say_steps:
        ours, early, drawn, _ = got[label]
        speaker = label.split(":")[0].replace("v", "p")
        assert not early, (label, early)  # v8+ listeners hear after their next sense_body
        exact = [(c, h) for c, h in want[label] if c not in drawn and speaker not in drawn]
        assert set(exact) <= set(ours), (label, exact, ours)
        assert sorted((c, _masked(h)) for c, h in want[label]) == sorted((c, _masked(h)) for c, h in ours), label
    # an 11-character say (say_msg_size 10) and an illegal one are heard by nobody, as the
    # real server relayed them to nobody, while every listener was shown its cycles
    for label in ("v19: say 11 chars (> say_msg_size 10)", "v19: say with illegal character"):
        assert label in got and label not in want
        heard, _, _, shown = got[label]
        assert heard == [] and len(shown) >= 2, (label, shown)


async def test_without_relay_nobody_hears_another_player(tmp_path):
    # relay off: the speaker hears only its own say's echo; the other player, shown its
    # cycles all along, hears nothing
    server = FakeServer(ServeConfig(port=0, time_scale=2.0, case_log=str(tmp_path / "c.jsonl")))
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        a = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
        b = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
        for s in (a, b):
            await s.bind(("127.0.0.1", 0))
        await a.sendto(b"(init TeamA (version 7))\0", ("127.0.0.1", port))
        await b.sendto(b"(init TeamA (version 7))\0", ("127.0.0.1", port))
        _, where = await a.recvfrom(65536)
        await a.sendto(b"(say hello)\0", where)
        # until the speaker has its echo and the other player has been shown three cycles
        # since (a relayed say would have reached it by then: v7 hears at once)
        heard, bodies, echoes = [], 0, []
        with trio.fail_after(10):
            while not echoes:
                data, _ = await a.recvfrom(65536)
                if data.startswith(b"(hear"):
                    echoes.append(data.rstrip(b"\0"))
            while bodies < 3:
                data, _ = await b.recvfrom(65536)
                if data.startswith(b"(hear"):
                    heard.append(data)
                bodies += data.startswith(b"(sense_body")
        nursery.cancel_scope.cancel()
    assert heard == []
    assert echoes == [b'(hear 0 self "hello")']  # as rcssserver echoes a v7 say (s2c transcripts)


def test_a_player_connects_with_its_full_hearing_capacity():
    """rcssserver's Player starts with hear_max of each team (here 2): both says before the
    first cycle are heard, a third is not."""
    from fakeserver.core.servercore import Opened, Send, ServerCore
    from fakeserver.protocol import ClientConnection, Init

    core = ServerCore(options=parse_rcss_options(["server::hear_max=2"]), relay_say=True)
    ids = []
    for port in (40001, 40002):
        got = core.receive_init_port(("127.0.0.1", port), ClientConnection(7).send(Init("T", 7.0)))
        ids.append(next(o.client for o in got.outputs if isinstance(o, Opened)))
    heard = []
    for word in (b"one", b"two", b"three"):
        got = core.receive_dedicated(ids[0], ("127.0.0.1", 40001), b"(say " + word + b")\0")
        heard += [o.data for o in got.outputs if isinstance(o, Send) and o.client == ids[1]]
    assert heard == [b'(hear 0 0 "one")\0', b'(hear 0 0 "two")\0']
