"""The synch-mode clock (``server::synch_mode``): a cycle sends the sense_body, the rest,
the classic sees due in it, then ``(think)``, back to back, and the next one goes out as soon
as ``(done)`` came, after 1250 ms at most.

Each expert is in a game of its own (it never sees another), so each client's cycles run on
their own: a client's next cycle goes out as soon as *it* sent ``(done)``, whatever the others
do, and N experts present N problems at once where rcssserver's one barrier would hold each
cycle for the slowest. Only where the clients share one game (``--relay-say``: they hear each
other) is there one cycle for all, going on once every client sent ``(done)``. Before
kick-off, and while a client is shown nothing and nothing is queued for it, each of its
cycles also waits 50 ms, as rcssserver's do before kick-off.

The clients' sockets are read by the clock loop itself while it waits for every ``(done)``:
in one epoll (where the platform has it), without yielding for a short spin and then as they
become readable. A receive task per client would be woken by trio for every datagram the
loop had already read (tens of microseconds each, 22 clients a cycle)."""

from __future__ import annotations

import contextlib
import math
import select
import time as _time

import trio

from .clock import ClockHost
from .config import Runtime

__all__ = ["SYNCH_MAX_WAIT", "SynchClock"]

#: rcssserver's synch-mode wait for (done): 25 * 50 ms
SYNCH_MAX_WAIT = 1.25


#: rcssserver's sleep a cycle before kick-off (and, here, while a client is idle)
IDLE_PACE = 0.05
#: how fast a client's answers must have come (seconds, its recent mean) for the loop to
#: spin for its (done) rather than sleep in epoll
SPIN_ANSWERS_WITHIN = 0.0002
#: the longest the loop waits in its own epoll before it yields to trio (seconds)
YIELD_EVERY = 0.004
#: the longest the records of cycles started wait to be written while clients keep
#: answering at once (seconds); they are written before the loop waits in any case
FLUSH_EVERY = 0.001


class SynchClock:
    """The clock loop and socket reading of a synch-mode daemon (``server``: its
    :class:`~fakeserver.daemon.daemon.FakeServer`): a cycle each client on its own
    (:meth:`run_independent`), or one for every client (:meth:`run_shared`, where they share
    one game)."""

    stamps_arrivals = False

    def __init__(self, server: ClockHost) -> None:
        self.server = server
        self.poll = select.epoll() if hasattr(select, "epoll") else None
        self.by_fd: dict[int, Runtime] = {}
        self.done = trio.Event()  # without epoll: set when every client sent (done)
        #: the cycle's datagrams while they are made, sent together after
        self._outbox: list | None = None
        #: independent cycles: when each client was sent its (think), while it has not
        #: answered; when each client's next cycle may start (its (done) came); how fast
        #: each answers (a running mean, seconds); which clients' last cycle was idle
        self._thinking: dict[int, float] = {}
        self._due: dict[int, float] = {}
        self._answers_in: dict[int, float] = {}
        self._idle: set[int] = set()
        #: each client's cycles its own (fixed when the core is made)
        self.independent = server.core.view().independent

    async def run(self) -> None:
        if self.independent:
            await self.run_independent()
        else:
            await self.run_shared()

    async def run_independent(self) -> None:
        """Each client's cycles on their own: a cycle goes out as soon as the client's
        (done) for the last came (or 1250 ms passed), 50 ms later where it was idle.

        On a real clock (``spin`` > 0) the loop waits for answers in its own epoll, outside
        trio (whose wait costs a cancel scope and a re-registration a time: tens of
        microseconds an answer), and yields to trio at least every :data:`YIELD_EVERY` so
        that the control socket and the init port are served; with no client thinking, or
        on a virtual clock, it waits through trio."""
        server = self.server
        thinking, due, idle = self._thinking, self._due, self._idle
        direct = self.poll is not None and server.config.spin > 0
        spin = server.config.synch_spin
        yielded = flushed = _time.perf_counter()
        while True:
            if server.held:
                await server.until_released()
            now = trio.current_time()
            # (t + wait <= now, the very sum the sleeps below wait for: float-exact)
            late = [cid for cid, t in thinking.items() if t + SYNCH_MAX_WAIT <= now]
            for cid in late:
                del thinking[cid]
                due[cid] = now + (IDLE_PACE if cid in idle else 0.0)
            starting = [cid for cid, t in due.items() if t <= now]
            if starting:
                for cid in starting:
                    del due[cid]
                    thinking[cid] = now
                    # made and sent at once, each client's datagrams back to back
                    if server.begin_client_cycle(cid).idle:
                        idle.add(cid)
                    else:
                        idle.discard(cid)
                if _time.perf_counter() - flushed >= FLUSH_EVERY:
                    server.flush_log()
                    flushed = _time.perf_counter()
                continue  # a client answered meanwhile may be due at once
            # the records of the cycles started, written before waiting (and at least every
            # FLUSH_EVERY while clients keep answering at once): one write for many clients
            server.flush_log()
            flushed = _time.perf_counter()
            if not thinking and not due:
                await self.wait_readable_until(now + IDLE_PACE)  # nobody here: sleep in trio
                yielded = _time.perf_counter()
                continue
            fast = thinking and min(self._answers_in.get(c, 0.0) for c in thinking) < SPIN_ANSWERS_WITHIN
            if fast and self.spin_for_any_done(spin):  # an agent that answers at once
                if _time.perf_counter() - yielded > YIELD_EVERY:
                    await trio.lowlevel.checkpoint()
                    yielded = _time.perf_counter()
                continue
            wake = min(min(due.values(), default=math.inf), min(thinking.values(), default=math.inf) + SYNCH_MAX_WAIT)
            if direct:
                left = min(wake - trio.current_time(), yielded + YIELD_EVERY - _time.perf_counter())
                if left > 0:
                    for fd, _events in self.poll.poll(left):
                        rt = self.by_fd.get(fd)
                        if rt is not None and not rt.closed:
                            server.read_one(rt)  # (epoll says again while more wait)
                if _time.perf_counter() - yielded >= YIELD_EVERY:
                    await trio.lowlevel.checkpoint()  # the control socket and the init port
                    yielded = _time.perf_counter()
            else:
                await self.wait_readable_until(wake)
                yielded = _time.perf_counter()

    def opened(self, cid: int) -> None:
        """A player connected: its first cycle now (independent cycles)."""
        if self.independent:
            self._due[cid] = trio.current_time()

    def client_gone(self, cid: int) -> None:
        """A client is closed: it is waited for no more."""
        if not self.independent:
            self.check_all_done()
            return
        self._thinking.pop(cid, None)
        self._due.pop(cid, None)
        self._idle.discard(cid)
        self._answers_in.pop(cid, None)

    def client_done(self, cid: int | None = None) -> None:
        """A client sent (done): its next cycle may start (independent), or the cycle may
        be over (shared)."""
        if not self.independent:
            self.check_all_done()
            return
        sent = self._thinking.pop(cid, None)
        if sent is None:
            return
        now = trio.current_time()
        answered = now - sent
        mean = self._answers_in.get(cid)
        self._answers_in[cid] = answered if mean is None else 0.8 * mean + 0.2 * answered
        self._due[cid] = now + (IDLE_PACE if cid in self._idle else 0.0)

    def spin_for_any_done(self, seconds: float) -> bool:
        """Read the clients' sockets without yielding until some client's next cycle is due
        or ``seconds`` passed; True if one is."""
        deadline = _time.perf_counter() + seconds
        while True:
            self.read_ready()
            if self._due and min(self._due.values()) <= trio.current_time():
                return True
            if _time.perf_counter() >= deadline:
                return False

    async def wait_readable_until(self, deadline: float) -> None:
        """Sleep until a client's socket is readable (then read them) or ``deadline``."""
        left = deadline - trio.current_time()
        if left <= 0:
            self.read_ready()
            return
        if self.poll is None:
            await trio.sleep(min(left, 0.001))
            for rt in list(self.server.runtimes.values()):
                if not rt.closed:
                    self.server.read_client(rt)
            return
        with trio.move_on_after(left):
            await trio.lowlevel.wait_readable(self.poll.fileno())
        self.read_ready()

    async def run_shared(self) -> None:
        """One cycle for every client (they share one game): it goes on once every client
        sent (done), after 1250 ms at most."""
        server, core = self.server, self.server.core
        k = 0
        yielded = _time.perf_counter()
        while True:
            if server.held:
                await server.until_released()
            now = core.view()
            if not now.started or not now.live:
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
            for cid in core.view().live:
                think = core.think(cid)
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
