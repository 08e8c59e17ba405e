"""``fakeserver observe``: the recording proxy in front of our own daemon (standing in for
rcssserver), with agents over loopback UDP. What the proxy records must be, byte for byte
(NULs aside), what the agents received and sent; the recording imports to the cases the
daemon logged."""

from __future__ import annotations

import gzip
import json
import socket
import subprocess
import sys

import pytest
import trio

from fakeserver.bridge.recording import PlayerRecorder, datagram_text, split_messages
from fakeserver.daemon.control import handle_request
from fakeserver.daemon.daemon import FakeServer, ServeConfig
from fakeserver.daemon.observe import ObserveProxy, Only, parse_only
from fakeserver.protocol import compress
from sequences.cases.caselog import read_caselog
from sequences.cases.seqfile import sequence_to_lines

from helpers import numbered_sequence


class RawAgent:
    """An agent on a plain socket that keeps every datagram it sent and got, in order."""

    def __init__(self, port: int, team: str, version: int = 19):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5)
        self.port, self.team, self.version = port, team, version
        self.log: list[tuple[str, bytes]] = []
        self.sources: list[int] = []
        self.quiet = False  # set: send nothing more, only keep what arrives

    def drain(self, wait: float = 0.3) -> None:
        """Read what has come, until nothing comes for ``wait`` seconds."""
        self.sock.settimeout(wait)
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                return
            self.log.append(("s2c", data))

    def send(self, data: bytes, addr) -> None:
        if self.quiet:
            return
        self.sock.sendto(data, addr)
        self.log.append(("c2s", data))

    def play(self, cycles: int, seconds: float = 20.0) -> None:
        import time

        self.send(f"(init {self.team} (version {self.version}))\0".encode(), ("127.0.0.1", self.port))
        server = None
        answered = set()
        end = time.monotonic() + seconds
        while time.monotonic() < end and not self.quiet:
            try:
                data, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                break
            self.sock.settimeout(1.0)  # the game is over when the server falls silent
            self.log.append(("s2c", data))
            self.sources.append(addr[1])
            server = addr
            if data.startswith(b"(think)"):
                self.send(b"(done)\0", server)
            elif data.startswith(b"(sense_body "):
                t = int(data.split(b" ", 2)[1])
                if t not in answered:
                    answered.add(t)
                    # two commands in one datagram: .lsf splits them into two lines
                    self.send(f"(dash {len(answered)})(turn_neck 1)\0".encode(), server)


SENSE_BODY_V9 = (  # from ../shared/data/krislet_small_1.lsf
    "(sense_body 0 (view_mode high normal) (stamina 8000 1) (speed 0 0) (head_angle 0) (kick 0) "
    "(dash 0) (turn 0) (say 0) (turn_neck 0) (catch 0) (move 0) (change_view 0) (arm (movable 0) "
    "(expires 0) (target 0 0) (count 0)) (focus (target none) (count 0)) (tackle (expires 0) (count 0)))"
)


def read_jsonl(path):
    with gzip.open(path, "rt") as fh:
        return [json.loads(line) for line in fh]


async def test_recorded_traces_are_what_the_agents_got_and_sent(tmp_path):
    server = FakeServer(ServeConfig(port=0, clock="synch", case_log=str(tmp_path / "cases.jsonl")))
    async with trio.open_nursery() as nursery:
        port = await nursery.start(server.serve)
        proxy = ObserveProxy(("127.0.0.1", port), ("127.0.0.1", 0), tmp_path / "traces")
        proxy_port = proxy.address()[1]
        served = trio.Event()

        async def serve_proxy():
            await trio.to_thread.run_sync(proxy.serve)
            served.set()

        nursery.start_soon(serve_proxy)
        for team in ("A", "B"):
            seq = numbered_sequence(30, f"s{team}")
            await handle_request(server, {"op": "feed", "sequence": list(sequence_to_lines(seq)), "to": f"{team}:1"})
        agents = [RawAgent(proxy_port, team) for team in ("A", "B")]
        async with trio.open_nursery() as inner:
            for a in agents:
                inner.start_soon(trio.to_thread.run_sync, a.play, 30)
            await server.wait("sA", timeout=30)
            await server.wait("sB", timeout=30)
            for a in agents:
                a.quiet = True
        server.pause()  # nothing more from the server: what is in flight can be waited for
        with trio.fail_after(20):  # until every datagram either way went through the proxy
            while True:
                for a in agents:
                    await trio.to_thread.run_sync(a.drain, 0.02)
                if proxy.forwarded == sum(len(a.log) for a in agents):
                    break
        proxy.stop()
        with trio.fail_after(60):
            await served.wait()  # serve() returns once the writer has written everything
        nursery.cancel_scope.cancel()
    for team, agent in zip(("A", "B"), agents, strict=True):
        # the agent's replies come first from the listen port's mirror of the dedicated port
        assert agent.sources[0] != proxy_port and len(set(agent.sources)) == 1
        (path,) = (tmp_path / "traces").glob(f"{team}_[lr]_1.jsonl.gz")
        recorded = read_jsonl(path)
        for direction in ("s2c", "c2s"):  # each way in order (the two ways interleave by timing)
            assert [r["raw"] for r in recorded if r["dir"] == direction] == [
                data.replace(b"\0", b"").decode("latin-1") for d, data in agent.log if d == direction
            ]
        assert any(b"\0" in data for _, data in agent.log)  # NULs kept on the wire
        times = [r["t"] for r in recorded]
        assert times == sorted(times)
        with gzip.open(str(path).replace(".jsonl", ".lsf"), "rt") as fh:
            lsf = fh.read().splitlines()
        sent = sum(1 for d, data in agent.log if d == "c2s" and data.startswith(b"(dash"))
        assert sum(line.startswith("(dash ") for line in lsf) == sent
        assert sum(line == "(turn_neck 1)" for line in lsf) == sent
    summary = json.loads((tmp_path / "traces" / "summary.json").read_text())
    by_player = {s["player"].split("_")[0]: s for s in summary["players"]}
    sent_a = sum(1 for d, data in agents[0].log if d == "c2s" and data.startswith(b"(dash"))
    # every cycle it was shown: its 30 problems and, in synch mode, the idle one first
    assert by_player["A"]["body_commands"]["dash"] == sent_a >= 31
    assert by_player["A"]["cycles"] >= 30

    # the recording imports to the cases the daemon logged: the same actions at the same times
    from fakeserver.bridge.importer import import_any

    (path,) = (tmp_path / "traces").glob("A_[lr]_1.jsonl.gz")
    cb, _ = import_any([str(path)])
    imported = {c.time: c.action for e in cb.episodes for c in e.cases if c.action.name == "dash"}
    logged = [r for r in read_caselog(tmp_path / "cases.jsonl").cases if r.sequence == "sA"]
    assert len(logged) == 30
    for r in logged:
        assert (imported[r.cycle].name, imported[r.cycle].args) == (r.action.name, r.action.args)


def test_recorder_inflates_zlib_strips_nuls_and_names_the_player():
    rec = PlayerRecorder("client_x")
    assert rec.datagram(0.0, "c2s", b"(init Team (version 7))\0").jsonl == ()
    lines = rec.datagram(0.1, "s2c", b"(init r 3 before_kick_off)\0")
    assert rec.name == "Team_r_3"
    assert [json.loads(x)["raw"] for x in lines.jsonl] == ["(init Team (version 7))", "(init r 3 before_kick_off)"]
    z = compress(b"(sense_body 12 (view_mode high normal))\0", 1)
    out = rec.datagram(0.2, "s2c", z)
    assert json.loads(out.jsonl[0])["raw"] == "(sense_body 12 (view_mode high normal))"
    assert rec.summary()["compressed"] == 1 and rec.summary()["cycles"] == 1
    assert datagram_text(b"(dash 10)\0\0") == ("(dash 10)", False)


def test_reconnect_names_the_player_and_a_rejected_init_does_not():
    rec = PlayerRecorder("client_x")
    rec.datagram(0.0, "c2s", b"(init Team (version 99))")
    rec.datagram(0.0, "s2c", b"(error illegal_client_version)\0")
    assert rec.name is None
    rec.datagram(0.0, "c2s", b"(reconnect Team 4)")
    rec.datagram(0.0, "s2c", b"(reconnect l play_on)\0")
    assert rec.name == "Team_l_4"


@pytest.mark.parametrize(
    "text, parts",
    [
        ("(dash 10)(turn_neck 5)", ["(dash 10)", "(turn_neck 5)"]),
        ('(say "a)(b")(turn 3)', ['(say "a)(b")', "(turn 3)"]),
        ("(dash 10) junk", ["(dash 10)", "junk"]),
        ("(move (x", ["(move (x"]),
    ],
)
def test_split_messages(text, parts):
    assert split_messages(text) == parts


def test_only():
    only = Only([parse_only("ORCA:7"), parse_only("Krislet")])
    assert only.wants("ORCA", 7) and not only.wants("ORCA", 8) and only.wants("Krislet", 3)
    assert Only().wants("Anyone", 1)
    with pytest.raises(ValueError):
        parse_only("ORCA:x")


def test_a_killed_proxy_leaves_a_readable_recording(tmp_path):
    """The proxy as a process, killed with SIGKILL mid-game: its gzip recording has no end, and
    ``fakeserver import`` still reads every whole line of it."""
    import time

    daemon_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    daemon_sock.bind(("127.0.0.1", 0))  # a stand-in server that answers the init by hand
    daemon_sock.settimeout(5)
    out = tmp_path / "traces"
    proc = subprocess.Popen(
        [sys.executable, "-m", "fakeserver", "observe", "--server", f"127.0.0.1:{daemon_sock.getsockname()[1]}",
         "--listen", "127.0.0.1:0", "-o", str(out)],
        stderr=subprocess.PIPE, text=True,
    )
    try:
        line = proc.stderr.readline()
        while not line.startswith("observe:"):
            line = proc.stderr.readline()
        listen = int(line.split("agents to ", 1)[1].split(",", 1)[0].rsplit(":", 1)[1])
        agent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        agent.bind(("127.0.0.1", 0))
        agent.settimeout(5)
        agent.sendto(b"(init K (version 9))\0", ("127.0.0.1", listen))
        _, up = daemon_sock.recvfrom(4096)
        dedicated = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        dedicated.bind(("127.0.0.1", 0))
        dedicated.sendto(b"(init l 2 before_kick_off)\0", up)
        _, mirror = agent.recvfrom(4096)
        assert mirror[1] != listen
        for t in range(1, 21):
            dedicated.sendto(SENSE_BODY_V9.replace("(sense_body 0 ", f"(sense_body {t} ").encode() + b"\0", up)
            agent.recvfrom(4096)
            agent.sendto(f"(dash {t})".encode(), mirror)
            assert dedicated.recvfrom(4096)[0] == f"(dash {t})".encode()
        from fakeserver.bridge.importer import import_any

        deadline = time.monotonic() + 20
        path = out / "K_l_2.jsonl.gz"
        while time.monotonic() < deadline:  # until the recording holds the 20 dashes
            if path.exists() and _dashes(path) >= 20:
                break
            time.sleep(0.02)
    finally:
        proc.kill()
        proc.wait()
    cb, reports = import_any([str(path)])
    assert sum(len(e.cases) for e in cb.episodes) >= 19
    # every line before the kill is read; where the writer had no time to close the stream,
    # the import says, once, where it was cut short
    errors = reports[0].errors
    assert len(errors) <= 1 and all("cut short" in msg for _line, msg in errors), errors


def _dashes(path) -> int:
    """Dashes a gzip recording holds so far (a stream without its end read up to its last
    flush)."""
    import zlib

    data = zlib.decompressobj(wbits=31).decompress(path.read_bytes())
    return data.count(b'(dash ')
