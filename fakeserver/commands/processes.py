"""The processes around a presentation: ``fakeserver serve`` as a subprocess on free
loopback ports, SIGTERM as Ctrl-C, and the progress bar."""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from ..daemon.control import ControlClient, default_control_path

__all__ = ["free_port", "sigterm_as_interrupt", "start_daemon", "stop_daemon", "ProgressBar"]


def free_port(kind: int) -> int:
    """A free loopback port of ``kind`` (SOCK_DGRAM or SOCK_STREAM), for local runs."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def sigterm_as_interrupt():
    """SIGTERM (a ``timeout`` around the command, a supervisor) ends the run as Ctrl-C does:
    through the ``finally`` that stops the experts' process groups and the daemon."""

    def handler(signum, _frame):
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: nothing to install
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def start_daemon(
    case_log: str, logdir: Path, clock: str, time_scale: float, options: list[str]
) -> tuple[subprocess.Popen, int, ControlClient]:
    """``fakeserver serve`` as a subprocess on free loopback ports, its log in ``logdir``;
    (process, UDP port, a connected control client) once it answers."""
    port = free_port(socket.SOCK_DGRAM)
    # the control socket where the daemon puts it by default: a Unix socket only this user
    # can open, named by the UDP port
    control = default_control_path(port)
    command = [
        sys.executable, "-m", "fakeserver", "serve",
        "--port", str(port),
        "--clock", clock, "--time-scale", str(time_scale),
        "--case-log", str(case_log), "--log-format", "json",
        *options,
    ]  # fmt: skip
    with (Path(logdir) / "server.log").open("ab") as server_log:
        server = subprocess.Popen(command, stderr=server_log)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise RuntimeError(f"the fake server exited at start (see {logdir}/server.log)")
        try:
            return server, port, ControlClient(unix=control, timeout=30)
        except OSError:
            time.sleep(0.1)
    stop_daemon(server)
    raise RuntimeError("the fake server did not start")


def stop_daemon(server: subprocess.Popen, grace: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``grace`` seconds (a daemon busy preparing a large feed
    may not get to its signal handler in time)."""
    server.terminate()
    try:
        server.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait(timeout=10)




class ProgressBar:
    """A rich progress bar on a terminal (problems answered, rate, time left); nothing
    otherwise. Called as ``bar(done, total)``."""

    def __init__(self, show: bool, out) -> None:
        self.show = show and getattr(out, "isatty", lambda: False)()
        self._p = None
        self._task = None
        self._t0 = time.monotonic()

    def __enter__(self) -> ProgressBar:
        if self.show:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._p = Progress(
                TextColumn("problems answered"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[rate]}"),
                TimeElapsedColumn(),
                TextColumn("left"),
                TimeRemainingColumn(),
            )
            self._p.__enter__()
            self._task = self._p.add_task("problems", total=None, rate="")
            self._t0 = time.monotonic()
        return self

    def __call__(self, done: int, total: int) -> None:
        if self._p is not None:
            dt = time.monotonic() - self._t0
            rate = f"{done / dt:,.0f}/s" if dt > 0 else ""
            self._p.update(self._task, completed=done, total=total, rate=rate)

    def __exit__(self, *exc) -> None:
        if self._p is not None:
            self._p.__exit__(*exc)
