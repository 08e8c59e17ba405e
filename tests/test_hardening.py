"""One datagram or request never ends the daemon: the crashes found by fuzzing, each
reproduced, and hypothesis over extreme numbers through the codec, the core and the case log."""

from __future__ import annotations

import contextlib
import json
import math

import pytest
import trio
from hypothesis import given, settings
from hypothesis import strategies as st

from fakeserver.core.servercore import Received, Send, ServerCore
from fakeserver.daemon.control import handle_request
from fakeserver.daemon.daemon import FakeServer, ServeConfig
from fakeserver.protocol import ClientConnection, Init, ProtocolError, parse_player_datagram
from sequences.cases.caselog import CaseLogWriter, read_caselog
from sequences.cases.seqfile import SequenceFileError, read_sequence_text, sequence_to_lines

from helpers import numbered_sequence

ADDR = ("127.0.0.1", 40001)
ILLEGAL_VERSION = b"(error no_more_player_or_goalie_or_illegal_client_version)\0"


@pytest.mark.parametrize("version", ["nan", "inf", "-inf", "1e309", "3e9", "-nan"])
def test_an_init_with_a_version_no_int_can_hold_is_refused_as_rcssserver_does(version):
    core = ServerCore()
    got = core.receive_init_port(ADDR, f"(init T (version {version}))\0".encode())
    assert got.outputs == (Send(None, ADDR, ILLEGAL_VERSION),)
    assert core.live == []


def _connected() -> tuple[ServerCore, int]:
    core = ServerCore()
    got = core.receive_init_port(ADDR, ClientConnection(19).send(Init("T", 19.0)))
    cid = next(o.client for o in got.outputs if type(o).__name__ == "Opened")
    core.queue.enqueue(core.queue.new(numbered_sequence(3), "t", None))
    core.begin_cycle(0)
    return core, cid


@pytest.mark.parametrize(
    "text, args",
    [
        ("(dash " + "9" * 400 + ")", [math.inf]),
        ("(dash 1e309)", [math.inf]),
        ("(dash -1e309 1e999)", [-math.inf, math.inf]),
        ("(move 1e309 0)", [math.inf, 0.0]),
        ("(turn_neck 1e999)(turn 1e-400)", [0.0]),
    ],
)
def test_numbers_beyond_a_double_are_read_as_strtod_reads_them_and_logged(tmp_path, text, args):
    core, cid = _connected()
    got = core.receive_dedicated(cid, ADDR, text.encode() + b"\0")
    assert isinstance(got, Received) and not got.datagram.syntax_error
    (pending,) = [r for r in core.begin_cycle(1).records if hasattr(r, "step")]
    path = tmp_path / "cases.jsonl"
    writer = CaseLogWriter(path)
    writer.write_case(core.case_record(pending))
    writer.close()
    for line in path.read_text().splitlines():
        json.loads(line, parse_constant=lambda c: pytest.fail(f"not JSON: {c}"))
    (case,) = read_caselog(path).cases
    assert list(case.action.args) == args


extreme = st.sampled_from(
    ["nan", "inf", "1e309", "-1e309", "1e-400", "9" * 309, "-" + "9" * 400, "0x1p1024", "1e", "."]
)
commands = st.sampled_from(["dash", "turn", "turn_neck", "kick", "move", "catch", "tackle",
                            "change_view", "pointto", "attentionto", "compression", "say"])  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(commands, st.lists(extreme, max_size=3)), min_size=1, max_size=4))
def test_extreme_numbers_never_raise_past_the_codec_nor_the_core(tmp_path_factory, cmds):
    text = "".join(f"({name} {' '.join(values)})" for name, values in cmds).encode()
    with contextlib.suppress(ProtocolError):  # only ProtocolError may leave the codec
        parse_player_datagram(text + b"\0")
    core, cid = _connected()
    core.receive_dedicated(cid, ADDR, text + b"\0")
    records = [r for r in core.begin_cycle(1).records if hasattr(r, "step")]
    path = tmp_path_factory.mktemp("log") / "c.jsonl"
    writer = CaseLogWriter(path)
    for r in records:
        writer.write_case(core.case_record(r))
    writer.close()
    log = read_caselog(path)
    assert not log.errors and len(log.cases) == len(records) == 1


def test_a_sequence_number_of_hundreds_of_digits_is_a_file_error():
    lines = list(sequence_to_lines(numbered_sequence(1)))
    lines[1] = lines[1].replace('"dist":10.0', '"dist":' + "9" * 400, 1)
    with pytest.raises(SequenceFileError, match=r"problems\[0\]\.see\[0\]\.dist"):
        read_sequence_text("\n".join(lines))


@pytest.mark.parametrize("timeout", [math.nan, 1e308, 10**400, -1, True, "5"])
async def test_a_wait_with_a_bad_timeout_gets_an_error(tmp_path, timeout):
    server = FakeServer(ServeConfig(port=0, case_log=str(tmp_path / "c.jsonl")))
    with trio.fail_after(5):
        reply = await handle_request(server, {"op": "wait", "timeout": timeout})
    assert reply["ok"] is False and "timeout" in reply["error"]


async def test_pause_pause_resume_leaves_the_clock_running(autojump_clock, tmp_path):
    server = FakeServer(ServeConfig(port=0, spin=0, case_log=str(tmp_path / "c.jsonl")))
    async with trio.open_nursery() as nursery:
        await nursery.start(server.serve)
        await trio.sleep(0.55)
        for op in ("pause", "pause", "resume"):
            await handle_request(server, {"op": op})
        before = server.core.view().cycle
        await trio.sleep(1.0)
        nursery.cancel_scope.cancel()
    assert server.core.view().cycle >= before + 9


async def _control(tmp_path, monkeypatch, **limits):
    from fakeserver.daemon import control

    for name, value in limits.items():
        monkeypatch.setattr(control, name, value)
    server = FakeServer(ServeConfig(port=0, case_log=str(tmp_path / "c.jsonl")))
    return server, control


async def test_a_line_too_long_gets_a_reply_then_the_connection_closes(tmp_path, monkeypatch):
    server, control = await _control(tmp_path, monkeypatch, MAX_LINE=100_000)
    async with trio.open_nursery() as nursery:
        port = await nursery.start(control.serve_control, server, "127.0.0.1", 0)
        stream = await trio.open_tcp_stream("127.0.0.1", port)
        with trio.fail_after(10):
            await stream.send_all(b'{"op":"status"}\n')  # a request first: answered
            reply = json.loads(await stream.receive_some(1 << 20))
            assert reply["ok"] is True
            for _ in range(30):  # 3 MB without a newline, in 100 kB pieces
                try:
                    await stream.send_all(b"x" * 100_000)
                except trio.BrokenResourceError:
                    break
            data = b""
            while True:
                chunk = await stream.receive_some(65536)
                if not chunk:
                    break
                data += chunk
        assert b"too long" in data
        nursery.cancel_scope.cancel()


async def test_a_silent_connection_is_closed(tmp_path, monkeypatch):
    server, control = await _control(tmp_path, monkeypatch, IDLE_TIMEOUT=0.3)
    async with trio.open_nursery() as nursery:
        port = await nursery.start(control.serve_control, server, "127.0.0.1", 0)
        stream = await trio.open_tcp_stream("127.0.0.1", port)
        with trio.fail_after(5):
            assert await stream.receive_some(100) == b""  # closed by the server
        nursery.cancel_scope.cancel()


def test_a_reconnect_cannot_take_a_playing_clients_slot():
    core, cid = _connected()  # presenting a play_on problem
    thief = ("127.0.0.1", 40999)
    got = core.receive_init_port(thief, b"(reconnect T 1)\0")
    assert got.outputs == (Send(None, thief, b"(error cannot_reconnect_while_playon)\0"),)
    assert [c.id for c in core.live] == [cid]
    for k in range(2, 6):  # the sequence ends: idle, the slot may be reconnected to
        core.begin_cycle(k)
    got = core.receive_init_port(thief, b"(reconnect T 1)\0")
    assert any(type(o).__name__ == "Opened" for o in got.outputs)


def test_at_shutdown_every_running_sequence_ends_incomplete():
    core, cid = _connected()
    (end,) = core.shutdown_records()
    assert not end.complete and end.reason == "shutdown" and end.problems == 3
    assert core.shutdown_records() == []


async def test_a_path_with_a_nul_gets_a_clear_error(tmp_path):
    server = FakeServer(ServeConfig(port=0, case_log=str(tmp_path / "c.jsonl")))
    reply = await handle_request(server, {"op": "feed", "path": "a\0b.jsonl"})
    assert reply == {"ok": False, "error": '"path" must be a file name (a string without NUL)'}


def _processes_with(word: str) -> list[int]:
    from pathlib import Path

    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmdline = (proc / "cmdline").read_bytes()
            except OSError:
                continue
            if word.encode() in cmdline:
                found.append(int(proc.name))
    return found


def test_run_stopped_by_sigterm_stops_its_experts_and_daemon(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from sequences.cases.seqfile import write_sequences

    seq = tmp_path / "s.jsonl"
    write_sequences(seq, [numbered_sequence(600, "long")])
    log = tmp_path / "cases.jsonl"
    team = f"Term{time.monotonic_ns() % 100000}"
    run = subprocess.Popen(
        [sys.executable, "-m", "fakeserver", "run", "--expert", "stub-reactive", "--team", team,
         "--clock", "realtime", "--sequences", str(seq), "-o", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not (log.exists() and '"kind":"case"' in log.read_text()):
        time.sleep(0.1)
    assert _processes_with(f"--team {team}") or _processes_with(team)
    run.send_signal(signal.SIGTERM)
    _out, err = run.communicate(timeout=30)
    assert run.returncode == 130, err.decode()[-500:]
    deadline = time.monotonic() + 10  # the stub expert and the daemon are gone
    while _processes_with(team) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _processes_with(team) == []
    lines = log.read_text().splitlines()
    assert '"kind":"sequence_end"' in lines[-1] and '"complete":false' in lines[-1]


def test_a_request_without_a_timeout_waits_as_long_as_its_reply_takes():
    """What ``fakeserver feed`` does with a large file: the connection's own timeout is
    short, the request's is none, and the reply that comes later is read."""
    import socket
    import threading

    from fakeserver.daemon.control import ControlClient

    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]

    def slow_server():
        conn, _ = listener.accept()
        with conn:
            conn.recv(1000)
            time.sleep(0.6)  # three times the connection's timeout
            conn.sendall(b'{"ok": true, "fed": []}\n')

    import time

    thread = threading.Thread(target=slow_server, daemon=True)
    thread.start()
    client = ControlClient("127.0.0.1", port, timeout=0.2)
    try:
        assert client.request({"op": "feed", "path": "big.jsonl"}, timeout=None)["ok"] is True
    finally:
        client.close()
        listener.close()
    thread.join(5)


def test_the_udp_port_answers_once_the_control_socket_does(tmp_path, daemon):
    import socket

    server = daemon(["--case-log", str(tmp_path / "c.jsonl")])  # back once its control socket answers
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(2)
        s.sendto(b"(init Early (version 19))\0", ("127.0.0.1", server.port))
        data, _ = s.recvfrom(65536)
    assert data.startswith(b"(init l 1 before_kick_off)")
