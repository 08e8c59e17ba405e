"""What the images in docker/ rely on and CI can check without a container engine
(docker/test.sh builds and runs them for real): the daemon image's dependencies are the
package's but scipy and pyarrow, and the daemon, fed over the control socket, loads
neither."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import trio

from fakeserver.commands.run import free_port
from sequences.cases.seqfile import write_sequences

from helpers import ScriptedAgent, numbered_sequence

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("scipy", "pyarrow", "matplotlib")  # what the daemon image leaves out


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~ \[]", requirement, maxsplit=1)[0].lower()


def test_the_daemon_image_has_the_dependencies_but_scipy_and_pyarrow():
    docker = (ROOT / "docker" / "Dockerfile").read_text()
    listed = re.search(r'ARG DAEMON_DEPS="([^"]+)"', docker).group(1).split()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    want = sorted(r.replace(" ", "") for r in project if _name(r) not in HEAVY)
    assert sorted(listed) == want
    assert {_name(r) for r in project} - {_name(r) for r in listed} == {"scipy", "pyarrow"}


async def test_the_daemon_serves_a_fed_sequence_without_scipy_or_pyarrow(tmp_path):
    """``fakeserver serve`` in a Python where scipy, pyarrow and matplotlib cannot be
    imported (as in the daemon image): fed inline, answered, logged."""
    port, cport = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_STREAM)
    seq = tmp_path / "seq.jsonl"
    write_sequences(seq, [numbered_sequence(15, "lean")])
    log = tmp_path / "cases.jsonl"
    blocked = "; ".join(f"sys.modules[{m!r}] = None" for m in HEAVY)
    code = (
        f"import sys; {blocked}; from fakeserver.commands.cli import main; "
        f"sys.exit(main(['serve', '--port', '{port}', '--control-port', '{cport}', "
        f"'--time-scale', '5', '--compile-workers', '0', '--case-log', {str(log)!r}]))"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)

    def cli(*args):
        return subprocess.run(
            [sys.executable, "-m", "fakeserver", *args, "--control-port", str(cport)],
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip

    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and cli("status").returncode != 0:
            time.sleep(0.2)
        agent = ScriptedAgent(port, team="Lean")
        await agent.connect()
        async with trio.open_nursery() as nursery:
            nursery.start_soon(agent.run, 15.0)
            fed = await trio.to_thread.run_sync(
                lambda: cli("feed", "--inline", str(seq), "--wait", "--timeout", "15")
            )
            nursery.cancel_scope.cancel()
        agent.close()
    finally:
        proc.terminate()
        _out, err = proc.communicate(timeout=10)
    assert fed.returncode == 0, (fed.stderr, err[-2000:])
    assert "lean: done, 15/15 presented" in fed.stdout
    assert sum('"kind":"case"' in line for line in log.read_text().splitlines()) == 15
    assert proc.returncode == 0 and "Traceback" not in err
