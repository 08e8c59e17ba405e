"""``fakeserver observe``: a recording UDP proxy between agents and a real rcssserver.

Agents send their init to the proxy's listen port as they would to port 6000. For each agent
the proxy opens a socket of its own towards the server and forwards; every address the server
answers from is mirrored by a socket of the proxy's: the server's init port by the listen
socket, each dedicated port by a fresh socket on the listen host. So the agent sees the same
change of port a real server gives, and its later datagrams reach the dedicated port they are
meant for. Datagrams pass unchanged (NULs and zlib included).

The forwarding loop is a plain poll loop (epoll where there is one), not trio: a relay's cost
is per datagram, and trio's per-call checkpoints would put tens of microseconds on each of the
44 datagrams a cycle of 22 players brings at once. Each socket's handler is found by its file
descriptor, and a mirror socket is connected to its agent, so the kernel keeps other senders
out and a datagram goes both ways without an address to build or parse. It does nothing but forward: each burst of datagrams, once
forwarded, goes as one message down a pipe to a writer process, which records them (JSON,
gzip, files). Recording in the forwarding loop put 2-3 ms on a burst (``bench/observe.py``).
The writer writes and flushes (gzip by a sync flush) each burst as it comes; when the
forwarding process dies, even by SIGKILL, the writer still reads what is in the pipe, closes
every file whole and writes the summary.

What is recorded is decided sans-IO by :class:`~fakeserver.bridge.recording.PlayerRecorder`.
"""

from __future__ import annotations

import contextlib
import fcntl
import gzip
import json
import multiprocessing
import os
import pickle
import select
import signal
import socket
import time
from pathlib import Path

import structlog

from ..bridge.recording import PlayerRecorder, RecordedLines
from .logs import configure_logging

__all__ = ["ObserveProxy", "Only", "parse_only"]

log = structlog.get_logger("fakeserver.observe")

_RECV = 65536
_HANDOFF = 1024  # datagrams held for the writer before it gets them even without a pause
#: how long the wire must be quiet before the writer is handed what came (seconds). A cycle's
#: datagrams come in bursts (sense_body and see at its start, the agents' answers soon after):
#: recording between bursts keeps the writer's work off the forwarding path on a small machine.
QUIET = 0.002
_F_SETPIPE_SZ = 1031  # fcntl.F_SETPIPE_SZ (Python 3.10+ names it; Linux only)


class Only:
    """``--only TEAM:UNUM`` / ``--only TEAM``: which players are recorded (all when empty)."""

    def __init__(self, items=()) -> None:
        self.items = tuple(items)

    def wants(self, team: str | None, unum: int | None) -> bool:
        if not self.items:
            return True
        return any(t == team and (u is None or u == unum) for t, u in self.items)


def parse_only(text: str) -> tuple[str, int | None]:
    team, sep, unum = text.rpartition(":")
    if not sep:
        return text, None
    if not team or not unum.isdigit():
        raise ValueError(f"--only {text!r}: expected TEAM:UNUM or TEAM")
    return team, int(unum)


class _Output:
    """One player's two files, written a burst at a time and flushed as they come."""

    def __init__(self, folder: Path, name: str, compress: bool) -> None:
        suffix = ".gz" if compress else ""
        stem = name
        n = 1
        while (folder / f"{stem}.jsonl{suffix}").exists() or (folder / f"{stem}.lsf{suffix}").exists():
            n += 1
            stem = f"{name}-{n}"  # never overwrite an earlier recording
        self.paths = (folder / f"{stem}.jsonl{suffix}", folder / f"{stem}.lsf{suffix}")
        self._files = [
            gzip.open(p, "wb", compresslevel=6) if compress else open(p, "wb")  # noqa: SIM115 - kept open for the recording
            for p in self.paths
        ]
        self._parts: tuple[list, list] = ([], [])

    def add(self, lines: RecordedLines) -> None:
        self._parts[0].extend(lines.jsonl)
        self._parts[1].extend(lines.lsf)

    def flush(self) -> None:
        for fh, part in zip(self._files, self._parts, strict=True):
            if part:
                fh.write(("\n".join(part) + "\n").encode("latin-1", "replace"))
                fh.flush()
                part.clear()

    def close(self) -> None:
        self.flush()
        for fh in self._files:
            fh.close()


class _Poller:
    """Sockets watched for reading, each with its handler data, found by file descriptor:
    epoll where the system has it, else poll."""

    def __init__(self) -> None:
        self._epoll = hasattr(select, "epoll")
        self._p = select.epoll() if self._epoll else select.poll()
        #: fd -> (socket, kind, link, server address)
        self.handlers: dict[int, tuple] = {}

    def add(self, sock: socket.socket, kind: str, link=None, server_addr=None) -> None:
        fd = sock.fileno()
        self.handlers[fd] = (sock, kind, link, server_addr)
        self._p.register(fd, select.POLLIN)

    def poll(self, timeout: float) -> list[tuple[int, int]]:
        return self._p.poll(timeout if self._epoll else timeout * 1000.0)

    def close(self) -> None:
        for sock, *_ in self.handlers.values():
            sock.close()
        self.handlers.clear()
        if self._epoll:
            self._p.close()


class _Link:
    """One agent: its address, its socket towards the server, and the proxy's sockets that
    mirror each address the server answered it from."""

    __slots__ = ("key", "agent", "up", "mirrors")

    def __init__(self, key: int, agent, up: socket.socket) -> None:
        self.key = key
        self.agent = agent
        self.up = up
        self.mirrors: dict[tuple, socket.socket] = {}  # server address -> proxy socket


class _Recording:
    """The writer's side: one recorder and one output per player; what ``summary.json`` says."""

    def __init__(self, out_dir: Path, only: Only, compress: bool) -> None:
        self.out_dir, self.only, self.compress = Path(out_dir), only, compress
        self.recorders: dict[int, PlayerRecorder] = {}
        self.outputs: dict[int, _Output] = {}
        self.skipped: set[int] = set()

    def burst(self, items) -> None:
        touched = set()
        for item in items:
            if item[0] == "link":
                _, key, fallback = item
                self.recorders[key] = PlayerRecorder(fallback)
                continue
            key, t, direction, data = item
            rec = self.recorders[key]
            named = rec.name is not None
            lines = rec.datagram(t, direction, data)
            if not named and rec.name is not None:
                self._named(key, rec)
            out = self.outputs.get(key)
            if out is not None:
                out.add(lines)
                touched.add(key)
        for key in touched:
            self.outputs[key].flush()

    def _named(self, key: int, rec: PlayerRecorder) -> None:
        if self.only.wants(rec.team, rec.unum):
            self.outputs[key] = out = _Output(self.out_dir, rec.name, self.compress)
            log.info("recording", player=rec.name, file=str(out.paths[0]))
        else:
            self.skipped.add(key)
            log.info("not recorded (--only)", player=rec.name)

    def close(self, totals: dict) -> list[dict]:
        """Close every file (a player the server never named is written under its address)
        and write ``summary.json``; returns the summary."""
        summary = []
        for key, rec in self.recorders.items():
            if key in self.skipped:
                continue
            rest = rec.held()
            if (rest.jsonl or rest.lsf) and key not in self.outputs and self.only.wants(rec.team, rec.unum):
                self.outputs[key] = _Output(self.out_dir, rec.fallback_name, self.compress)
            out = self.outputs.get(key)
            if out is None:
                continue
            out.add(rest)
            out.close()
            summary.append({**rec.summary(), "files": [str(p) for p in out.paths]})
        tmp = self.out_dir / "summary.json.tmp"
        tmp.write_text(json.dumps({"players": summary, **totals}, indent=1) + "\n")
        os.replace(tmp, self.out_dir / "summary.json")
        return summary


class _End(Exception):
    def __init__(self, totals: dict) -> None:
        self.totals = totals


def _burst(data: bytes) -> list:
    kind, payload = pickle.loads(data)
    if kind == "end":
        raise _End(payload)
    return payload


def _writer(conn, out_dir: str, only_items, compress: bool, log_format: str) -> None:
    """The writer process: bursts from the pipe until it closes (or says ``end``)."""
    configure_logging(log_format)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # forwarder decides when recording ends
    with contextlib.suppress(OSError):
        os.nice(10)  # the forwarder, the agents and the server come first on a busy machine
    rec = _Recording(Path(out_dir), Only(only_items), compress)
    totals: dict = {}
    ended = False
    cpu = os.times()
    cpu0 = cpu.user + cpu.system
    while not ended:
        items: list = []
        try:  # every burst already in the pipe, then one write and flush per file
            items.extend(_burst(conn.recv_bytes()))
            while conn.poll(0):
                items.extend(_burst(conn.recv_bytes()))
        except _End as end:
            totals, ended = end.totals, True
        except (EOFError, OSError):
            ended = True
        rec.burst(items)
    cpu = os.times()
    rec.close({**totals, "writer_cpu_s": round(cpu.user + cpu.system - cpu0, 3)})


class ObserveProxy:
    def __init__(
        self,
        server: tuple[str, int],
        listen: tuple[str, int] = ("127.0.0.1", 6100),
        out_dir: Path | str = "traces",
        *,
        only: Only | None = None,
        compress: bool = True,
        clock=time.monotonic,
        quiet: float = QUIET,
        log_format: str = "console",
    ) -> None:
        self.quiet = quiet
        host = socket.gethostbyname(server[0])
        self.server = (host, int(server[1]))
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        only = only or Only()
        self.clock = clock
        self._up_host = listen[0] if host.startswith("127.") else "0.0.0.0"
        self._poller: _Poller | None = _Poller()
        self.listen = self._socket(listen[0], listen[1])
        self.listen_host = listen[0]
        self._poller.add(self.listen, "listen")
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._poller.add(self._wake_r, "wake")
        self.links: dict[tuple, _Link] = {}
        self.forwarded = 0
        self.send_errors = 0
        self._stop = False
        ctx = multiprocessing.get_context("spawn")  # no fork of a process that may have threads
        child, self._pipe = ctx.Pipe(duplex=False)
        # room for about 15 cycles of 22 players, so a busy writer never stalls forwarding
        with contextlib.suppress(OSError):
            fcntl.fcntl(self._pipe.fileno(), _F_SETPIPE_SZ, 1 << 20)
        self._proc = ctx.Process(
            target=_writer, args=(child, str(self.out_dir), only.items, compress, log_format), daemon=False
        )
        self._proc.start()
        child.close()
        self.t0 = clock()
        self.summary: list[dict] = []
        self._cpu0 = 0.0

    # -- sockets ---------------------------------------------------------------------------

    @staticmethod
    def _socket(host: str, port: int) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.setblocking(False)
        try:
            s.bind((host, port))
        except OSError:
            s.close()
            raise
        return s

    def address(self) -> tuple[str, int]:
        return self.listen.getsockname()

    def stop(self) -> None:
        """Ask the loop to end (from a signal handler or another thread)."""
        self._stop = True
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")

    # -- the loop --------------------------------------------------------------------------

    def serve(self, duration: float | None = None) -> list[dict]:
        """Forward and record until :meth:`stop` (or ``duration`` seconds); returns the
        summary, one dict per player."""
        end = None if duration is None else self.clock() + duration
        pending: list = []
        last = 0.0  # when the last datagram came
        cpu = os.times()
        self._cpu0 = cpu.user + cpu.system
        poll, handlers = self._poller.poll, self._poller.handlers
        try:
            while not self._stop:
                now = self.clock()
                if pending and (now - last >= self.quiet or len(pending) >= _HANDOFF):
                    # a quiet moment (or a full hand): the writer's turn
                    self._pipe.send_bytes(pickle.dumps(("burst", pending), protocol=5))
                    pending = []
                if end is not None and now >= end:
                    break
                timeout = 1.0 if end is None else min(1.0, end - now)
                if pending:
                    timeout = min(timeout, max(0.0, last + self.quiet - now))
                ready = poll(timeout)
                if ready:
                    for fd, _events in ready:
                        self._drain(handlers[fd], pending)
                    last = self.clock()
        finally:
            self.close(pending)
        return self.summary

    def _drain(self, handler: tuple, pending) -> None:
        """One datagram from a ready socket (the poll is level-triggered: a socket with more
        is ready again at once; trying for more here would cost a failing receive on nearly
        every socket, since a cycle brings each player one or two datagrams)."""
        sock, kind, link, server_addr = handler
        try:
            if kind == "mirror":
                # connected to its agent: the kernel lets only that agent's datagrams in
                data = sock.recv(_RECV)
            else:
                data, src = sock.recvfrom(_RECV)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # e.g. ICMP port unreachable from a closed peer
            return
        t = self.clock() - self.t0
        try:
            if kind == "up":  # from the server
                direction = "s2c"
                if src == self.server:
                    self.listen.sendto(data, link.agent)
                else:
                    mirror = link.mirrors.get(src)
                    if mirror is None:
                        mirror = self._socket(self.listen_host, 0)
                        mirror.connect(link.agent)
                        link.mirrors[src] = mirror
                        self._poller.add(mirror, "mirror", link, src)
                    mirror.send(data)
            elif kind == "mirror":
                direction = "c2s"
                link.up.sendto(data, server_addr)
            elif kind == "listen":
                direction = "c2s"
                link = self.links.get(src)
                if link is None:
                    link = self._new_link(src, pending)
                link.up.sendto(data, self.server)
            else:  # "wake"
                return
            self.forwarded += 1
        except OSError:  # a full buffer or a gone peer: UDP drops it, as the network would
            self.send_errors += 1
        pending.append((link.key, t, direction, data))

    def _new_link(self, agent, pending) -> _Link:
        up = self._socket(self._up_host, 0)
        link = _Link(len(self.links), agent, up)
        self.links[agent] = link
        self._poller.add(up, "up", link)
        pending.append(("link", link.key, f"client_{agent[0]}_{agent[1]}"))
        log.info("agent", agent=f"{agent[0]}:{agent[1]}", via=up.getsockname()[1])
        return link

    def close(self, pending=()) -> None:
        """Hand the writer what is left, let it close every file and write ``summary.json``,
        close the sockets. Safe to call twice."""
        if self._poller is None:
            return
        cpu = os.times()
        totals = {"forwarded": self.forwarded, "send_errors": self.send_errors,
                  "forwarder_cpu_s": round(cpu.user + cpu.system - self._cpu0, 3)}
        try:
            if pending:
                self._pipe.send_bytes(pickle.dumps(("burst", list(pending)), protocol=5))
            self._pipe.send_bytes(pickle.dumps(("end", totals)))
        except OSError:
            pass
        self._pipe.close()
        self._proc.join(60)
        try:
            self.summary = json.loads((self.out_dir / "summary.json").read_text())["players"]
        except (OSError, ValueError, KeyError):
            self.summary = []
        self._poller.close()
        self._wake_w.close()
        self._poller = None

    def install_signals(self) -> None:
        """SIGINT and SIGTERM end the loop cleanly (files closed, summary written)."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self.stop())
