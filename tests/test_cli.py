"""The CLI as users run it: `fakeserver serve` as a subprocess, an agent on loopback,
`fakeserver feed --wait` and `fakeserver status`."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import trio

from fakeserver.commands.run import free_port
from sequences.cases.seqfile import write_sequences

from helpers import ScriptedAgent, numbered_sequence


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    return free_port(kind)


def _cli(*args, timeout=30, cwd=None):
    import tempfile

    return subprocess.run(
        [sys.executable, "-m", "fakeserver", *args], capture_output=True, text=True,
        timeout=timeout, cwd=cwd or tempfile.gettempdir(),  # a default output lands there, not here
    )


async def test_serve_feed_status_end_to_end(tmp_path, daemon):
    """The daemon, the CLI clients (finding it by its UDP port: its default control socket)
    and an agent on loopback, as users run them."""
    seq = tmp_path / "seq.jsonl"
    write_sequences(seq, [numbered_sequence(20, "cli-seq")])
    log = tmp_path / "cases.jsonl"
    server = daemon(
        ["--time-scale", "5", "--case-log", str(log), "--log-format", "json", "player::player_types=7"],
        stderr=subprocess.PIPE,
    )
    where = server.control_args
    agent = ScriptedAgent(server.port, team="Cli")
    await agent.connect()
    from fakeserver.protocol import ChangeView

    await agent.sock.sendto(agent.conn.send(ChangeView("narrow")), agent.server_addr)
    async with trio.open_nursery() as nursery:
        nursery.start_soon(agent.run, 15.0)
        fed = await trio.to_thread.run_sync(lambda: _cli("feed", str(seq), "--wait", "--timeout", "15", *where))
        status = await trio.to_thread.run_sync(lambda: _cli("status", "--json", *where))
        nursery.cancel_scope.cancel()
    agent.close()
    server.stop()
    err = server.process.stderr.read().decode()
    assert fed.returncode == 0, fed.stderr
    assert "cli-seq: done, 20/20 presented" in fed.stdout
    st = json.loads(status.stdout)
    assert st["clients"][0]["team"] == "Cli" and st["feeds"][0]["state"] == "done"
    cases = [json.loads(line) for line in log.read_text().splitlines() if '"kind":"case"' in line]
    assert len(cases) == 20
    logs = [json.loads(line) for line in err.splitlines() if line.startswith("{")]
    assert any(e["event"] == "connected" and e["team"] == "Cli" and e["unum"] == 1 for e in logs)
    assert any(e["event"] == "sequence end" and e["sequence"] == "cli-seq" for e in logs)


def test_errors_are_one_clear_line(tmp_path):
    bad = _cli("serve", "server::nonsense=1")
    assert bad.returncode == 2 and "unknown option server::nonsense" in bad.stderr
    nobody = _cli("status", "--control-port", str(_free_port(socket.SOCK_STREAM)))
    assert nobody.returncode == 1 and "no server on the control socket" in nobody.stderr
    place = _cli("serve", "--place", "x:99")
    assert place.returncode == 2 and "--place wants SIDE:UNUM" in place.stderr
    spin = _cli("serve", "--synch-spin", "-1")
    assert spin.returncode == 2 and "--synch-spin must be between 0 and 100 ms" in spin.stderr
    for workers in ("-2", "1000"):  # a thousand processes would not be a typo's price
        w = _cli("serve", "--compile-workers", workers)
        assert w.returncode == 2 and "--compile-workers must be between -1" in w.stderr
        assert len(w.stderr.strip().splitlines()) == 1


def test_import_of_a_crlf_trace_names_its_episode_and_sequence_takes_it_whole(tmp_path, data_dir):
    crlf = tmp_path / "krislet_crlf.lsf"
    text = (data_dir / "krislet_small_1.lsf").read_text(encoding="latin-1")
    crlf.write_bytes(text.replace("\n", "\r\n").encode("latin-1"))
    cb = tmp_path / "cb.jsonl"
    done = _cli("import", str(crlf), "-o", str(cb))
    assert done.returncode == 0, done.stderr
    assert "260 cases" in done.stdout and not done.stderr.strip()
    assert "episode krislet_crlf: Carleton l 1, 260 cases" in done.stdout
    seq = tmp_path / "all.jsonl"
    done = _cli("sequence", "--case-base", str(cb), "--episode", "krislet_crlf", "-o", str(seq))
    assert done.returncode == 0, done.stderr
    assert "260 problems" in done.stdout


def test_the_clock_asked_for_is_the_clock_the_agents_are_told(tmp_path, daemon):
    """``serve --clock synch`` without ``server::synch_mode=true``: server_param says synch
    mode (helios-base answers (think) only then); ``--clock realtime`` over
    ``server::synch_mode=true`` says it is off."""
    for clock, words, want in (("synch", [], b"(synch_mode 1)"), ("realtime", ["server::synch_mode=true"], b"(synch_mode 0)")):
        # its default case log, cases.jsonl, goes to tmp_path
        server = daemon(["--clock", clock, *words], cwd=tmp_path)
        port = server.port
        agent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            agent.bind(("127.0.0.1", 0))
            agent.settimeout(0.5)
            got = b""
            deadline = time.monotonic() + 15
            while b"(server_param" not in got and time.monotonic() < deadline:
                agent.sendto(b"(init Clock (version 19))\0", ("127.0.0.1", port))
                for _ in range(6):
                    try:
                        data, _addr = agent.recvfrom(65536)
                    except TimeoutError:
                        break
                    if data.startswith(b"(server_param"):
                        got = data
                        break
            assert want in got, (clock, got[:200])
        finally:
            agent.close()
            server.stop()


async def test_feed_inline_sends_the_lines_for_a_server_that_cannot_read_the_file(tmp_path, daemon):
    """A daemon in a container reads its own files, not the host's: ``feed --inline`` sends
    the file's text (gzip read here), and a bad line's error still names the file."""
    import gzip

    plain = tmp_path / "plain.jsonl"
    write_sequences(plain, [numbered_sequence(12, "inline-seq")])
    packed = tmp_path / "host-only.jsonl.gz"
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    bad = tmp_path / "bad.jsonl"
    lines = plain.read_text().splitlines()
    bad.write_text("\n".join([lines[0], lines[1], '{"scene": 5}', *lines[3:]]) + "\n")
    log = tmp_path / "cases.jsonl"
    # TCP, as a container's control socket is reached from the host
    server = daemon(["--time-scale", "5", "--case-log", str(log)], control="tcp")
    where = server.control_args
    wrong = _cli("feed", "--inline", str(bad), *where)
    agent = ScriptedAgent(server.port, team="Inline")
    await agent.connect()
    async with trio.open_nursery() as nursery:
        nursery.start_soon(agent.run, 15.0)
        fed = await trio.to_thread.run_sync(
            lambda: _cli("feed", "--inline", str(packed), "--wait", "--timeout", "15", *where)
        )
        nursery.cancel_scope.cancel()
    agent.close()
    server.stop()
    assert wrong.returncode == 1 and f"{bad}:3" in wrong.stderr, wrong.stderr
    assert fed.returncode == 0, fed.stderr
    assert "inline-seq: done, 12/12 presented" in fed.stdout
    assert sum('"kind":"case"' in line for line in log.read_text().splitlines()) == 12
