"""The synch-mode clock (``server::synch_mode``): each cycle sends the core's cycle, the
classic sees due in it, then ``(think)``, back to back, and goes on as soon as every client
sent ``(done)``, after 1250 ms at most.

The clients' sockets are read by the clock loop itself while it waits for every ``(done)``:
in one epoll (where the platform has it), without yielding for a short spin and then as they
become readable. A receive task per client would be woken by trio for every datagram the
loop had already read (tens of microseconds each, 22 clients a cycle)."""

from __future__ import annotations

import contextlib
import select
import time as _time

import trio

from .config import Runtime

__all__ = ["SYNCH_MAX_WAIT", "SynchClock"]

#: rcssserver's synch-mode wait for (done): 25 * 50 ms
SYNCH_MAX_WAIT = 1.25


class SynchClock:
    """The clock loop and socket reading of a synch-mode daemon (``server``: its
    :class:`~fakeserver.daemon.daemon.FakeServer`)."""

    stamps_arrivals = False

    def __init__(self, server) -> None:
        self.server = server
        self.poll = select.epoll() if hasattr(select, "epoll") else None
        self.by_fd: dict[int, Runtime] = {}
        self.done = trio.Event()  # without epoll: set when every client sent (done)
        #: the cycle's datagrams while they are made, sent together after
        self._outbox: list | None = None

    async def run(self) -> None:
        server, core = self.server, self.server.core
        k = 0
        yielded = _time.perf_counter()
        while True:
            if server.held:
                await server.until_released()
            if not core.started or not core.live:
                # rcssserver sleeps 50 ms per cycle before kick-off; with nobody to wait
                # for we do the same rather than spin
                await trio.sleep(0.05)
            self.read_ready()  # what came since (while idle, say) counts in the cycle ending
            self.done = trio.Event()
            # the cycle's datagrams are made first and sent back to back: an agent woken by
            # its sense_body then finds its see and (think) queued, rather than going back to
            # sleep between them (each wake-up of a sleeping CPU costs both sides)
            self._outbox = []
            cycle = server.begin_cycle(k)
            for _offset, cid, kind, index in cycle.later:
                message = core.later_message(cid, kind, index)
                if message is not None:
                    server.send(message)
            for c in list(core.live):
                think = core.think(c.id)
                if think is not None:
                    server.send(think)
            outbox, self._outbox = self._outbox, None
            for rt, data in outbox:
                server.send_now(rt, data)
            server.flush_log()
            if not self.spin_for_done(server.config.synch_spin):
                await self.wait_for_done()
                yielded = _time.perf_counter()
            elif _time.perf_counter() - yielded > 0.001:
                # the spin never yields: let the control socket and the init port in
                await trio.lowlevel.checkpoint()
                yielded = _time.perf_counter()
            k += 1

    def send(self, rt: Runtime, data: bytes) -> None:
        """While a cycle is made its datagrams wait to go out together."""
        if self._outbox is not None:
            self._outbox.append((rt, data))
        else:
            self.server.send_now(rt, data)

    async def read_client(self, rt: Runtime) -> None:
        """The client's task: with epoll the clock loop reads its socket, and the task only
        holds it open until the client is closed; without, it reads as datagrams arrive."""
        if self.poll is not None:
            with self.registered(rt):
                await trio.sleep_forever()
        await self.server.receive_as_they_arrive(rt)

    def client_done(self) -> None:
        """A client sent (done) or went away: the cycle may be over."""
        self.check_all_done()

    def rephase(self, cid: int) -> None:
        """Synch mode keeps no phase: its cycles run as fast as the clients answer."""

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
                self.server.read_client(rt)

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
                server.read_client(rt)
            still = set(core.waiting_for_done())
            waiting = [rt for rt in waiting if not rt.closed and rt.client_id in still]
            if not waiting:
                return True
            if _time.perf_counter() >= deadline:
                return False
