"""Who may use the control socket: by default a Unix socket only the daemon's user can open
(mode 0600 in a folder of mode 0700, named by the UDP port, gone with the daemon), found by
``fakeserver status``; TCP only on request. The daemon runs as a subprocess, as users run it;
its runtime folder is the test's own (``XDG_RUNTIME_DIR``)."""

from __future__ import annotations

import os
import socket
import stat
import subprocess
import sys
import time

from fakeserver.commands.processes import free_port, stop_daemon
from fakeserver.daemon.control import ControlClient, default_control_path


def _env(runtime) -> dict:
    return {**os.environ, "XDG_RUNTIME_DIR": str(runtime)}


def _cli(runtime, *args, timeout=30):
    return subprocess.run(
        [sys.executable, "-m", "fakeserver", *args],
        capture_output=True, text=True, timeout=timeout, env=_env(runtime), cwd=runtime,
    )  # fmt: skip


def _serve(daemon, runtime, control="unix"):
    """The daemon, as users run it, in the test's own runtime folder (its control socket's
    default place); back once its control socket answers."""
    return daemon(["--case-log", str(runtime / "cases.jsonl")], control=control, env=_env(runtime), cwd=runtime)


def _until_status(runtime, proc, *args) -> subprocess.CompletedProcess:
    """``fakeserver status`` until the daemon answers (15 s at most)."""
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode()
        got = _cli(runtime, "status", "--json", *args)
        if got.returncode == 0:
            return got
        time.sleep(0.2)
    raise AssertionError("the daemon did not answer")


def test_the_default_path_is_in_the_users_runtime_folder(tmp_path):
    assert default_control_path(6000, {"XDG_RUNTIME_DIR": str(tmp_path)}) == str(
        tmp_path / "rcss-fakeserver" / "6000.sock"
    )
    # no runtime folder (unset, or not there): a folder of the user's own under /tmp
    expected = f"/tmp/rcss-fakeserver-{os.getuid()}/6001.sock"
    assert default_control_path(6001, {}) == expected
    assert default_control_path(6001, {"XDG_RUNTIME_DIR": str(tmp_path / "absent")}) == expected
    assert len(default_control_path(65535, {})) < 107  # within a Unix socket's path


def test_by_default_only_the_user_can_open_it_and_it_goes_with_the_daemon(tmp_path, daemon):
    server = _serve(daemon, tmp_path)
    port = server.port
    try:
        got = _cli(tmp_path, "status", "--json", "--port", str(port))  # found by its UDP port
        assert got.returncode == 0 and '"port": %d' % port in got.stdout
        path = tmp_path / "rcss-fakeserver" / f"{port}.sock"
        st = os.stat(path)
        assert stat.S_ISSOCK(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o600
        assert stat.S_IMODE(os.stat(path.parent).st_mode) == 0o700
        with ControlClient(unix=str(path)) as c:  # the Python client, at the same path
            assert c.request({"op": "status"})["port"] == port
        # nothing listens on TCP unless asked
        with socket.socket() as probe:
            assert probe.connect_ex(("127.0.0.1", 6010)) != 0 or _not_ours(port)
    finally:
        rc = server.stop()
    assert rc == 0
    assert not path.exists()
    # another port's daemon is not this one
    other = _cli(tmp_path, "status", "--port", str(free_port(socket.SOCK_DGRAM)))
    assert other.returncode == 1 and "no server on the control socket" in other.stderr
    assert "rcss-fakeserver" in other.stderr


def _not_ours(port: int) -> bool:
    """Something else listens on 6010 (another program on this machine): then it is not
    this daemon, which answers for ``port``."""
    try:
        with ControlClient("127.0.0.1", 6010, timeout=2) as c:
            return c.request({"op": "status"}).get("port") != port
    except (OSError, ValueError):
        return True


def test_a_folder_others_may_enter_is_refused(tmp_path):
    folder = tmp_path / "rcss-fakeserver"
    folder.mkdir(mode=0o755)
    folder.chmod(0o755)
    got = subprocess.run(
        [sys.executable, "-m", "fakeserver", "serve", "--port", str(free_port(socket.SOCK_DGRAM)),
         "--case-log", str(tmp_path / "cases.jsonl")],
        capture_output=True, text=True, timeout=30, env=_env(tmp_path), cwd=tmp_path,
    )  # fmt: skip
    assert got.returncode == 1
    assert f"its folder {folder} is not a folder of this user's that only it may enter" in got.stderr
    assert list(folder.iterdir()) == []


def test_both_kinds_at_once_are_refused(tmp_path):
    for command in ("serve", "status"):
        got = _cli(tmp_path, command, "--control-unix", str(tmp_path / "c.sock"), "--control-port", "7000")
        assert got.returncode == 1
        assert "give --control-unix or --control-port/--control-host, not both" in got.stderr


def test_an_explicit_path_is_mode_0600_and_tcp_is_there_on_request(tmp_path, daemon):
    path = tmp_path / "here.sock"
    # not the launcher's default socket: this one's path is polled here
    proc = subprocess.Popen(
        [sys.executable, "-m", "fakeserver", "serve", "--port", str(free_port(socket.SOCK_DGRAM)),
         "--case-log", str(tmp_path / "cases.jsonl"), "--control-unix", str(path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env(tmp_path), cwd=tmp_path,
    )  # fmt: skip
    try:
        _until_status(tmp_path, proc, "--control-unix", str(path))
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    finally:
        assert stop_daemon(proc) == 0
    server = _serve(daemon, tmp_path, control="tcp")
    got = _cli(tmp_path, "status", "--json", *server.control_args)
    assert got.returncode == 0 and '"port": %d' % server.port in got.stdout
    assert not (tmp_path / "rcss-fakeserver" / f"{server.port}.sock").exists()
    assert server.stop() == 0


def test_a_control_path_too_long_is_one_clear_line(tmp_path):
    long = tmp_path / ("a" * 120 + ".sock")
    got = subprocess.run(
        [sys.executable, "-m", "fakeserver", "serve", "--port", str(free_port(socket.SOCK_DGRAM)),
         "--case-log", str(tmp_path / "cases.jsonl"), "--control-unix", str(long)],
        capture_output=True, text=True, timeout=30, env=_env(tmp_path), cwd=tmp_path,
    )  # fmt: skip
    assert got.returncode == 1
    assert got.stderr.strip().splitlines() == [
        f"fakeserver serve: cannot bind the control socket {long}: AF_UNIX path too long"
    ]


def test_an_os_error_reads_as_a_line_says_it():
    import errno

    from sequences.cases.storage import describe_error

    assert describe_error(OSError(errno.ENOSPC, "No space left on device")) == "no space left on device"
    assert describe_error(OSError(errno.ENAMETOOLONG, "AF_UNIX path too long")) == "AF_UNIX path too long"
