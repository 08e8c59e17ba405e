"""Monitors: rcssserver 19's answer to ``(dispinit version 5)`` (s2a "monitor init on port
6000"): every server parameter, the player parameters and the player types from a dedicated
port, then ``(show ...)`` every cycle."""

from __future__ import annotations

import json
import re

import trio

from fakeserver.core.monitor import idle_player, show_text
from fakeserver.core.options import parse_rcss_options
from fakeserver.daemon.daemon import FakeServer, ServeConfig

from paths import TRANSCRIPTS
from transcripts import meta


def _monitor_replies():
    out = []  # c27 is the monitor of "monitor init on port 6000 (brief)"
    for line in (TRANSCRIPTS / "s2a_init_port_errors.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if rec.get("client") == "c27" and rec.get("dir") == "recv":
            out.append(rec["raw"])
    return out


def test_show_is_formatted_as_rcssserver_formats_it():
    recorded = next(r for r in _monitor_replies() if r.startswith("(show "))
    players = []
    for side, unum, state, quality, angle in re.findall(
        r"\(\((l|r) (\d+)\) 0 (0x\d+|0) [-\d]+ -37 0 0 0 0 \(v (h|l) (\d+)\)", recorded
    ):
        flags = int(state, 16) if state != "0" else 0
        players.append(idle_player(side, int(unum), bool(flags & 1), bool(flags & 8), quality=quality, angle=float(angle)))
    assert len(players) == 22
    text = show_text(5, 0, "before_kick_off", "TeamA", "TeamB", players)
    assert (text + "\0").encode("latin-1") == recorded.encode("latin-1")


async def test_a_monitor_gets_the_parameters_and_then_a_show_every_cycle(tmp_path):
    recorded = _monitor_replies()
    transcript = TRANSCRIPTS / "s2a_init_port_errors.jsonl"
    options = parse_rcss_options(meta(transcript)["server_cmd"][1:])
    server = FakeServer(
        ServeConfig(port=0, clock="realtime", time_scale=5.0, options=options, case_log=str(tmp_path / "c.jsonl"))
    )
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        player = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
        await player.bind(("127.0.0.1", 0))
        await player.sendto(b"(init TeamA (version 19) (goalie))\0", ("127.0.0.1", port))
        with trio.fail_after(5):
            to_player = [(await player.recvfrom(65536))[0] for _ in range(22)]
        mon = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
        await mon.bind(("127.0.0.1", 0))
        await trio.sleep(0.05)
        await mon.sendto(b"(dispinit version 5)\0", ("127.0.0.1", port))
        got, sources = [], set()
        with trio.fail_after(5):
            while sum(g.startswith(b"(show ") for g in got) < 3:
                data, addr = await mon.recvfrom(65536)
                got.append(data)
                sources.add(addr[1])
        # the version 1 (binary) monitor is refused with rcssserver's error
        old = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
        await old.bind(("127.0.0.1", 0))
        await old.sendto(b"(dispinit)\0", ("127.0.0.1", port))
        with trio.fail_after(5):
            refused, where = await old.recvfrom(65536)
        # a version no int holds (strtod's infinity) is refused the same way, not a failure
        await old.sendto(b"(dispinit version 1e999)\0", ("127.0.0.1", port))
        with trio.fail_after(5):
            huge, _ = await old.recvfrom(65536)
        await mon.sendto(b"(dispbye)\0", ("127.0.0.1", next(iter(sources))))
        nursery.cancel_scope.cancel()
    assert sources and port not in sources  # all from a dedicated port
    # the parameters, byte for byte as the real server sends a monitor: every server
    # parameter (coach_msg_file and max_monitors too, which no player is sent), the player
    # parameters (the real server's random seed aside) and the types its players get
    assert got[0].decode("latin-1") == recorded[0]
    seedless = re.compile(r"\(random_seed [-\d]+\)")
    assert seedless.sub("", got[1].decode("latin-1")) == seedless.sub("", recorded[1])
    assert got[2:20] == [d for d in to_player if d.startswith(b"(player_type ")]
    show = got[20].decode("latin-1")
    assert show.startswith("(show 0 (pm 1) (tm TeamA null 0 0) ((b) 0 0 0 0) ((l 1) 0 0x9 -3 -37 ")
    assert "(v h 120)" in show  # a v19 player is in synch-see: normal view is 120 degrees
    assert refused == b"(error illegal_client_version)\0" and where[1] == port
    assert huge == b"(error illegal_client_version)\0"
