"""Non-blocking UDP sockets for the daemon: sends are plain system calls, receives wait for
readability once and then drain every datagram already queued.

trio's own socket wrapper yields to the scheduler on every call; at thousands of cycles a
second, three sends and two receives per cycle, that overhead was most of the daemon's time.
A UDP send to loopback does not block unless the buffer is full, and then the datagram is
dropped, as the kernel would drop it on a real network.
"""

from __future__ import annotations

import errno
import socket
import struct
import sys
import time

import trio

from sequences.cases.storage import describe_error

__all__ = ["UdpSocket"]

_BATCH = 256
#: Linux's SO_TIMESTAMPNS (asm-generic, x86 and arm): the kernel stamps each datagram with
#: the CLOCK_REALTIME it arrived at, as a struct timespec in the ancillary data
_SO_TIMESTAMPNS = 35
_TIMESPEC = struct.Struct("@qq")
_ANC_SIZE = socket.CMSG_SPACE(_TIMESPEC.size) if hasattr(socket, "CMSG_SPACE") else 0


class UdpSocket:
    __slots__ = ("_sock", "dropped", "stamped")

    def __init__(self, host: str, port: int = 0) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.setblocking(False)
        try:
            sock.bind((host, port))
        except OSError:
            sock.close()
            raise
        self._sock = sock
        self.dropped = 0
        #: the kernel stamps arrivals (:meth:`stamp_arrivals`)
        self.stamped = False

    def stamp_arrivals(self) -> bool:
        """Ask the kernel to stamp each datagram with when it arrived (Linux); True if it
        will. :meth:`recv_ready_stamped` then says how long a datagram waited in the queue:
        a task that was busy when the datagram came does not make it look late."""
        if not sys.platform.startswith("linux") or not _ANC_SIZE:
            return False
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
        except OSError:
            return False
        self.stamped = True
        return True

    def fileno(self) -> int:
        return self._sock.fileno()

    def getsockname(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def connect(self, addr) -> None:
        self._sock.connect(addr)

    def send(self, data: bytes) -> None:
        """Send on a connected socket; OSError (ECONNREFUSED: the peer's port is gone) goes to
        the caller."""
        try:
            self._sock.send(data)
        except BlockingIOError:
            self.dropped += 1

    def sendto(self, data: bytes, addr) -> None:
        try:
            self._sock.sendto(data, addr)
        except BlockingIOError:
            self.dropped += 1

    def recv_ready(self, size: int = 65536) -> list[bytes]:
        """Every datagram already queued, without waiting (connected sockets); OSError
        (ECONNREFUSED: the peer's port is gone) goes to the caller."""
        out = []
        while len(out) < _BATCH:
            try:
                out.append(self._sock.recv(size))
            except BlockingIOError:
                break
        return out

    def recv_one(self, size: int = 65536) -> bytes | None:
        """One datagram already queued, or None (connected sockets; OSError as
        :meth:`recv_ready`): for a loop that waits on level-triggered readiness, which says
        again while more are queued, without the system call that finds the queue empty."""
        try:
            return self._sock.recv(size)
        except BlockingIOError:
            return None

    async def recv_stamped_batch(self, size: int = 65536) -> list[tuple[bytes, float]]:
        """Wait for at least one datagram, return every one queued (connected sockets), each
        with its age: seconds it waited since the kernel stamped its arrival (0.0 where it is
        not stamped)."""
        await trio.lowlevel.wait_readable(self._sock)
        return self.recv_ready_stamped(size)

    def recv_ready_stamped(self, size: int = 65536) -> list[tuple[bytes, float]]:
        if not self.stamped:
            return [(data, 0.0) for data in self.recv_ready(size)]
        out = []
        while len(out) < _BATCH:
            try:
                data, anc, _flags, _addr = self._sock.recvmsg(size, _ANC_SIZE)
            except BlockingIOError:
                break
            age = 0.0
            for level, kind, cdata in anc:
                if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(cdata) >= _TIMESPEC.size:
                    sec, nsec = _TIMESPEC.unpack_from(cdata)
                    age = max(0.0, time.time() - (sec + nsec * 1e-9))
            out.append((data, age))
        return out

    async def recvfrom_batch(self, size: int = 65536) -> list[tuple[bytes, tuple]]:
        await trio.lowlevel.wait_readable(self._sock)
        out = []
        while len(out) < _BATCH:
            try:
                out.append(self._sock.recvfrom(size))
            except BlockingIOError:
                break
            except OSError:  # an ICMP error for an earlier send from this port
                continue
        return out

    def close(self) -> None:
        self._sock.close()


def listen(host: str, port: int) -> UdpSocket:
    """The init port's socket; a port in use says so in one line (and what to do)."""
    try:
        return UdpSocket(host, port)
    except OSError as exc:
        busy = exc.errno == errno.EADDRINUSE
        hint = " (rcssserver or another fakeserver running? --port picks another)" if busy else ""
        raise OSError(
            exc.errno, f"cannot listen on UDP {host}:{port}: {describe_error(exc)}{hint}"
        ) from None
