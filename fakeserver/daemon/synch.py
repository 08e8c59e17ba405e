"""Synch mode's reading of the clients' sockets, by the clock loop itself while it waits for
every ``(done)``: the sockets in one epoll (where the platform has it), read without yielding
for a short spin and then as they become readable, at most rcssserver's 1.25 s. A receive
task per client would be woken by trio for every datagram the loop had already read (tens of
microseconds each, 22 clients a cycle)."""

from __future__ import annotations

import contextlib
import select
import time as _time

import trio

from .config import Runtime

__all__ = ["SYNCH_MAX_WAIT", "SynchReader"]

#: rcssserver's synch-mode wait for (done): 25 * 50 ms
SYNCH_MAX_WAIT = 1.25


class SynchReader:
    """The clients' sockets of a synch-mode daemon (``server``: its core, runtimes and
    ``_read_client``)."""

    def __init__(self, server) -> None:
        self.server = server
        self.poll = select.epoll() if hasattr(select, "epoll") else None
        self.by_fd: dict[int, Runtime] = {}
        self.done = trio.Event()  # without epoll: set when every client sent (done)

    @property
    def polls(self) -> bool:
        """The clock loop reads the sockets (else each client's task does)."""
        return self.poll is not None

    @contextlib.contextmanager
    def registered(self, rt: Runtime):
        """The client's socket among those read, while the block runs."""
        fd = rt.sock.fileno()
        self.by_fd[fd] = rt
        self.poll.register(fd, select.EPOLLIN)
        try:
            yield
        finally:
            self.by_fd.pop(fd, None)
            with contextlib.suppress(OSError, ValueError):
                self.poll.unregister(fd)

    def close(self) -> None:
        if self.poll is not None:
            self.poll.close()

    def new_cycle(self) -> None:
        self.done = trio.Event()

    def check_all_done(self) -> None:
        if self.server.core.all_done():
            self.done.set()

    def read_ready(self) -> None:
        """Every datagram queued on the clients' sockets, read now (one epoll poll says
        which sockets have any)."""
        if self.poll is None:
            return
        for fd, _events in self.poll.poll(0):
            rt = self.by_fd.get(fd)
            if rt is not None and not rt.closed:
                self.server._read_client(rt)

    async def wait_for_done(self) -> None:
        """Wait until every client sent (done), at most rcssserver's 1.25 s, reading the
        sockets as they become readable."""
        if self.poll is None:
            with trio.move_on_after(SYNCH_MAX_WAIT):
                await self.done.wait()
            return
        core = self.server.core
        deadline = trio.current_time() + SYNCH_MAX_WAIT
        while not core.all_done():
            left = deadline - trio.current_time()
            if left <= 0:
                return
            # a client closed meanwhile (by the control socket, say) makes all_done true
            # without a datagram: look again at least every 50 ms
            with trio.move_on_after(min(0.05, left)):
                await trio.lowlevel.wait_readable(self.poll.fileno())
            self.read_ready()

    def spin_for_done(self, seconds: float) -> bool:
        """Read the clients' sockets without yielding until every client sent (done) or
        ``seconds`` passed: an agent that answers at once is served without a trip through
        the scheduler (rcssserver with ``synch_micro_sleep=0`` spins the same way). True if
        every client is done."""
        core, server = self.server.core, self.server
        if self.poll is not None:
            deadline = _time.perf_counter() + seconds
            while True:
                self.read_ready()
                if core.all_done():
                    return True
                if _time.perf_counter() >= deadline:
                    return False
        waiting = [server.runtimes[cid] for cid in core.waiting_for_done()]
        if not waiting:
            return True
        deadline = _time.perf_counter() + seconds
        while True:
            for rt in waiting:
                server._read_client(rt)
            still = set(core.waiting_for_done())
            waiting = [rt for rt in waiting if not rt.closed and rt.client_id in still]
            if not waiting:
                return True
            if _time.perf_counter() >= deadline:
                return False
