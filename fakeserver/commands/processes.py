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

__all__ = ["free_port", "sigterm_as_interrupt", "Daemon", "start_daemon", "stop_daemon", "ProgressBar"]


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


class Daemon:
    """``fakeserver serve`` as a subprocess on loopback, up once its control socket answers:
    what the engines, the tests and the benches start a daemon with. ``port``: its UDP init
    port (a free one by default; 0: the system picks it and the control socket must be TCP).
    ``control``: ``"unix"`` (the default socket of its port, :func:`default_control_path`)
    or ``"tcp"`` (a free TCP port). The rest go to ``fakeserver serve`` as they are; where
    its stderr goes is ``stderr`` (a file object, ``subprocess.PIPE`` or ``DEVNULL``)."""

    def __init__(
        self,
        args=(),
        *,
        port: int | None = None,
        control: str = "unix",
        stderr=subprocess.DEVNULL,
        cwd=None,
        env=None,
        ready_s: float = 15.0,
    ) -> None:
        if control not in ("unix", "tcp"):
            raise ValueError(f"control is 'unix' or 'tcp', not {control!r}")
        self.port = free_port(socket.SOCK_DGRAM) if port is None else port
        if control == "unix" and self.port == 0:
            raise ValueError("a daemon on a port the system picks needs control='tcp'")
        self.control_port = free_port(socket.SOCK_STREAM) if control == "tcp" else None
        self.control_unix = default_control_path(self.port, env) if control == "unix" else None
        where = ["--control-port", str(self.control_port)] if control == "tcp" else []
        self.command = [sys.executable, "-m", "fakeserver", "serve", "--port", str(self.port), *where, *args]
        self.process = subprocess.Popen(self.command, stderr=stderr, stdout=subprocess.DEVNULL, cwd=cwd, env=env)
        deadline = time.monotonic() + ready_s
        while True:
            if self.process.poll() is not None:
                raise RuntimeError(f"the fake server exited at start ({self.process.returncode})")
            try:
                self.client(timeout=5).close()
                return
            except OSError:
                if time.monotonic() > deadline:
                    self.stop()
                    raise RuntimeError("the fake server did not start") from None
                time.sleep(0.1)

    def client(self, timeout: float = 10.0) -> ControlClient:
        """A new client of its control socket."""
        if self.control_unix is not None:
            return ControlClient(unix=self.control_unix, timeout=timeout)
        return ControlClient("127.0.0.1", self.control_port, timeout=timeout)

    @property
    def control_args(self) -> list[str]:
        """The options that name its control socket to ``fakeserver feed``/``status``."""
        if self.control_unix is not None:
            return ["--port", str(self.port)]
        return ["--control-port", str(self.control_port)]

    def stop(self, grace: float = 10.0) -> int:
        """SIGTERM, then SIGKILL after ``grace`` seconds (a daemon busy preparing a large feed
        may not get to its signal handler in time); its exit status."""
        return stop_daemon(self.process, grace)

    def __enter__(self) -> Daemon:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def start_daemon(
    case_log: str, logdir: Path, clock: str, time_scale: float, options: list[str]
) -> tuple[subprocess.Popen, int, ControlClient]:
    """``fakeserver serve`` as a subprocess on a free loopback port (its control socket the
    default Unix socket of that port: only this user can open it), its log in ``logdir``;
    (process, UDP port, a connected control client) once it answers."""
    args = ["--clock", clock, "--time-scale", str(time_scale), "--case-log", str(case_log), "--log-format", "json", *options]
    with (Path(logdir) / "server.log").open("ab") as server_log:
        try:
            daemon = Daemon(args, stderr=server_log)
        except RuntimeError as exc:
            raise RuntimeError(f"{exc} (see {logdir}/server.log)") from None
    return daemon.process, daemon.port, daemon.client(timeout=30)


def stop_daemon(server: subprocess.Popen, grace: float = 10.0) -> int:
    """SIGTERM, then SIGKILL after ``grace`` seconds (a daemon busy preparing a large feed
    may not get to its signal handler in time); its exit status."""
    if server.poll() is not None:
        return server.returncode
    server.terminate()
    try:
        return server.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        server.kill()
        return server.wait(timeout=10)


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
