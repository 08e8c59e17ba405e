"""The init and error scenarios of s1, s2a, s2b and s2e replayed against the running daemon
over loopback UDP give the recorded replies (ports and times aside): which port a reply comes
from (the init port, or the client's own), and its bytes."""

from __future__ import annotations

import json

import pytest
import trio

from fakeserver.core.options import parse_rcss_options
from fakeserver.daemon.daemon import FakeServer, ServeConfig

from paths import TRANSCRIPTS
from transcripts import meta

_SKIP = ("(server_param", "(player_param", "(player_type", "(show ", "(sense_body", "(see ")


async def _replay(name: str, tmp_path):
    summary = json.loads((TRANSCRIPTS / f"{name}_summary.json").read_text())
    transcript = next(TRANSCRIPTS.glob(f"{name}_*.jsonl"))
    options = parse_rcss_options(meta(transcript)["server_cmd"][1:])
    server = FakeServer(ServeConfig(port=0, options=options, case_log=str(tmp_path / "c.jsonl")))
    results = []
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        socks: dict[str, trio.socket.SocketType] = {}
        dedicated: dict[str, tuple] = {}
        for step in summary:
            who = step["client"]
            if who == "-" or step["sent"].startswith("(dispinit"):
                continue
            sock = socks.get(who)
            if sock is None:
                sock = socks[who] = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
                await sock.bind(("127.0.0.1", 0))
            data = step["sent"].encode("latin-1") + (b"\0" if step["nul"] else b"")
            dest = str(step["dest_port"])
            if dest not in ("6000", "dedicated/last"):  # a stranger writes to a client's port
                target = next(a for n, a in dedicated.items() if n != who)
            elif dest == "6000" or who not in dedicated:
                target = ("127.0.0.1", port)
            else:
                target = dedicated[who]
            await sock.sendto(data, target)
            got = []
            with trio.move_on_after(0.15):  # a v8+ own hear comes after the next sense_body
                while True:
                    reply, addr = await sock.recvfrom(65536)
                    if addr[1] != port:
                        dedicated[who] = addr
                    text = reply.decode("latin-1")
                    if text.startswith(_SKIP) or not reply.endswith(b"\0"):
                        continue
                    got.append((addr[1] == port, reply))
            recorded = [
                (p in (6000, 6001, 6002), r.encode("latin-1"))
                for _t, p, r in step["replies"]
                if not r.startswith(_SKIP) and r.endswith("\0")
            ]
            results.append((step, got, recorded))
        nursery.cancel_scope.cancel()
    for s in socks.values():
        s.close()
    return results


@pytest.mark.parametrize("name", ["s2a", "s2b", "s2e"])
async def test_error_scenarios_over_udp(name, tmp_path):
    results = await _replay(name, tmp_path)
    assert len(results) >= 4
    for step, got, recorded in results:
        assert got == recorded, f"{step['label']}: sent {step['sent'][:40]!r}"


@pytest.mark.parametrize("version", [3, 7, 8, 13, 19])
async def test_init_over_udp_matches_s1(version, tmp_path):
    """The init reply sequence, from one dedicated port, is what s1 recorded (the types
    1..17 and the random seed vary per server start; here they are the fake's own)."""
    path = TRANSCRIPTS / f"s1_init_v{version}.jsonl"
    rows = [json.loads(line) for line in path.open()]
    recorded = []
    for r in rows[2:]:
        if r.get("dir") == "recv":
            if r["raw"].startswith(("(sense_body", "(see")):
                break
            recorded.append(r["raw"].encode("latin-1"))
    options = parse_rcss_options(meta(path)["server_cmd"][1:])
    server = FakeServer(ServeConfig(port=0, options=options, case_log=str(tmp_path / "c.jsonl")))
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        sock = trio.socket.socket(trio.socket.AF_INET, trio.socket.SOCK_DGRAM)
        await sock.bind(("127.0.0.1", 0))
        await sock.sendto(f"(init TeamA (version {version}))\0".encode(), ("127.0.0.1", port))
        got, ports = [], set()
        with trio.move_on_after(2):
            while len(got) < len(recorded):
                data, addr = await sock.recvfrom(65536)
                ports.add(addr[1])
                got.append(data)
        # and then the periodic messages start: a sense_body within the next cycle
        with trio.fail_after(1):
            data, addr = await sock.recvfrom(65536)
        nursery.cancel_scope.cancel()
    sock.close()
    assert len(ports) == 1 and port not in ports
    assert data.startswith(b"(sense_body 0 (view_mode high normal)") and addr[1] in ports

    def comparable(d: bytes) -> bytes:
        if d.startswith(b"(player_type (id ") and not d.startswith(b"(player_type (id 0)"):
            return b"(player_type ...)"
        if d.startswith(b"(player_type ") and version == 7 and not d.startswith(b"(player_type 0 "):
            return b"(player_type ...)"
        if d.startswith(b"(player_param"):
            import re

            return re.sub(rb"\(random_seed -?\d+\)", b"(random_seed N)", d)
        return d

    assert [comparable(d) for d in got] == [comparable(d) for d in recorded]
