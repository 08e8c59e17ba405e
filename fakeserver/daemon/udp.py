"""Non-blocking UDP sockets for the daemon: sends are plain system calls, receives wait for
readability once and then drain every datagram already queued.

trio's own socket wrapper yields to the scheduler on every call; at thousands of cycles a
second, three sends and two receives per cycle, that overhead was most of the daemon's time.
A UDP send to loopback does not block unless the buffer is full, and then the datagram is
dropped, as the kernel would drop it on a real network.
"""

from __future__ import annotations

import socket

import trio

__all__ = ["UdpSocket"]

_BATCH = 256


class UdpSocket:
    __slots__ = ("_sock", "dropped")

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

    async def recv_batch(self, size: int = 65536) -> list[bytes]:
        """Wait for at least one datagram, return every one queued (connected sockets)."""
        await trio.lowlevel.wait_readable(self._sock)
        return self.recv_ready(size)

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
