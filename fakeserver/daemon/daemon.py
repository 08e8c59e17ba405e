"""``fakeserver serve``: the trio UDP daemon, a thin shell around :class:`ServerCore`.

Sockets: the init port (``--port``, 6000) and, for every client, its own UDP socket on an
ephemeral port, ``connect()``-ed to the client like rcssserver's, so that every reply after
init comes from it and strangers' datagrams never reach us.

Clock modes:

* ``realtime``: a cycle every ``simulator_step`` (100 ms, divided by ``--time-scale``), cycle
  boundaries computed from one monotonic start; the core's cycle is sent at each boundary,
  what is due later in it at its offset (classic sees at rcssserver's 37.5 ms visual checks,
  or where the recording had them).
* ``synch``: ``server::synch_mode``: each cycle sends the core's cycle, the classic sees due
  in it, then ``(think)``, and goes on as soon as every client sent ``(done)``, after 1250 ms
  at most.

What a cycle sends, and what the case log records, is the core's (:mod:`fakeserver.core`);
this module owns the sockets, the clock, the case log file and the structured log.
"""

from __future__ import annotations

import gc
import time as _time

import structlog
import trio

from sequences.caselog import CaseLogWriter

from ..core.feeding import Feed
from ..core.phase import PhaseLock
from ..core.servercore import (
    Closed,
    Opened,
    Send,
    ServerCore,
)
from .clock import sleep_until_precisely
from .compiling import Compiler
from .config import Runtime, ServeConfig
from .notes import log_notes
from .records import CaseLogKeeper
from .status import CycleTiming, status_of, wait_for_feeds
from .synch import SynchReader
from .udp import UdpSocket, listen

__all__ = ["ServeConfig", "FakeServer"]

log = structlog.get_logger("fakeserver")

RECV_SIZE = 65536  # larger than rcssserver's 8192 buffer: the codec cuts as rcssserver does


class FakeServer:
    def __init__(self, config: ServeConfig) -> None:
        self.config = config
        self.core = ServerCore(
            options=config.options,
            place=list(config.place),
            as_observed=config.as_observed,
            silence_report=config.silence_report,
            relay_say=config.relay_say,
            seed=config.seed,
        )
        self.queue = self.core.queue
        #: the case log: records of closed cycles and ended sequences, written in order once
        #: the cycle's datagrams are out (the agent's time, not its wait); while the file
        #: does not take them the clock is held (:attr:`held`)
        self.records = CaseLogKeeper(
            CaseLogWriter(config.case_log, config.files), self.core, config.caselog_retry_s
        )
        self.runtimes: dict[int, Runtime] = {}
        #: what reads and compiles fed sequences off the loop (None: read as before)
        self.compiler = None if config.compile_workers is None else Compiler(config.compile_workers)
        self.paused = False  # by the control socket's pause
        self.timing = CycleTiming()
        self._resume = trio.Event()
        self._changed = trio.Event()  # set whenever a feed changes state
        self._nursery: trio.Nursery | None = None
        self._init_sock: UdpSocket | None = None
        self.port: int | None = None
        #: synch mode: the cycle's datagrams while they are made, sent together after
        self._outbox: list | None = None
        #: realtime: a new time for the next cycle boundary (:meth:`_rephase`), and the
        #: scope of the sleep until the boundary, to wake it
        self._next_boundary: float | None = None
        self._boundary_sleep: trio.CancelScope | None = None
        #: realtime: the lock of the cycle phase to a lone expert's own timer, where the
        #: recording says when it answered (:mod:`fakeserver.core.phase`); the start of the
        #: cycle being shown and the shift owed to the next boundary
        self._phase = PhaseLock() if config.clock == "realtime" and config.phase_lock else None
        #: synch mode: the clients' sockets read by the clock loop itself while it waits
        #: for (done) (:class:`~.synch.SynchReader`)
        self._synch = SynchReader(self) if config.clock == "synch" else None
        self._cycle_start: float | None = None
        self._phase_shift_s = 0.0

    # -- running ---------------------------------------------------------------------------

    @property
    def wire_time(self) -> int:
        return self.core.wire_time

    @property
    def cycle(self) -> int:
        return self.core.cycle

    async def serve(self, *, task_status=trio.TASK_STATUS_IGNORED) -> None:
        sock = listen(self.config.host, self.config.port)
        self._init_sock = sock
        self.port = sock.getsockname()[1]
        if self.compiler is not None:
            self.compiler.start()
        log.info(
            "listening",
            host=self.config.host,
            port=self.port,
            clock=self.config.clock,
            time_scale=self.config.time_scale,
        )
        try:
            async with trio.open_nursery() as nursery:
                self._nursery = nursery
                nursery.start_soon(self._init_port_loop)
                nursery.start_soon(self._clock_loop)
                task_status.started(self.port)
        finally:
            sock.close()
            for rt in self.runtimes.values():
                rt.sock.close()
            self.records.take(self.core.shutdown_records())
            self.records.close()
            if self.compiler is not None:
                self.compiler.close()
            if self._synch is not None:
                self._synch.close()

    def enqueue(self, feeds: list[Feed]) -> list[Feed]:
        """Queue prepared feeds. What they hold lives as long as the feed and holds no
        cycles, so it is moved out of the garbage collector's sight (``gc.freeze``: frozen
        objects are still freed by their reference counts when a feed is retired): a full
        collection then scans only what the cycles make, not every problem fed (nor the
        modules), and does not stall a cycle. A feed held as lines adds bytes, which the
        collector does not track anyway."""
        for feed in feeds:
            self.queue.enqueue(feed)
        gc.freeze()
        return feeds

    def held_prepared(self) -> int:
        """Problems of the feeds not finished that are held decoded (not as lines)."""
        return sum(f.size for f in self.queue.feeds if not f.state.finished and not f.compact)

    def versions_for(self, feed: Feed) -> set[int]:
        return self.core.versions_for(feed)

    def shutdown(self) -> None:
        if self._nursery is not None:
            self._nursery.cancel_scope.cancel()

    def pause(self) -> None:
        self.paused = True

    def resume(self) -> None:
        self.paused = False
        self._wake()

    @property
    def held(self) -> bool:
        """The clock stands: paused, or held by a case log that does not take records."""
        return self.paused or self.records.held

    def _wake(self) -> None:
        self._resume.set()
        self._resume = trio.Event()

    async def _until_released(self) -> None:
        while self.held:
            await self._resume.wait()

    # -- applying what the core returns ------------------------------------------------------

    def _apply(self, outputs) -> None:
        for out in outputs:
            if type(out) is Send:
                self._send(out)
            elif type(out) is Opened:
                self._open(out)
            elif type(out) is Closed:
                self._closed_socket(out)

    def _note(self, notes) -> None:
        """The core's notes, as log lines (and wake-ups for whoever waits on feeds)."""
        if log_notes(notes, self.runtimes, log):
            self._changed.set()
            self._changed = trio.Event()

    def _open(self, out: Opened) -> None:
        sock = UdpSocket(self.config.host, 0)
        sock.connect(out.addr)
        if self._phase is not None and self.config.spin > 0:
            # the lock times answers by their arrival, not by when the loop got to them
            # (a real clock only: a virtual one has no kernel stamps to agree with)
            sock.stamp_arrivals()
        if out.slot is None:  # a monitor
            bound = log.bind(client=out.client, monitor=self.core.monitors[out.client].version)
        else:
            bound = log.bind(
                client=out.client,
                team=out.slot.team,
                side=out.slot.side,
                unum=out.slot.unum,
                version=out.slot.version,
            )
        rt = Runtime(out.client, sock, bound)
        self.runtimes[out.client] = rt
        bound.info("connected", addr=f"{out.addr[0]}:{out.addr[1]}", port=sock.getsockname()[1])
        self._nursery.start_soon(self._client_loop, rt)
        if out.slot is not None:
            self._rephase(out.client)

    def _rephase(self, cid: int) -> None:
        """A lone expert whose first sequence has recorded timing: its first cycle starts
        where the recording's did after the init reply (now), as an exact replay times it, so
        that the recorded cycles have the same phase against the agent's own timer."""
        if self.config.clock != "realtime" or len(self.core.live) != 1:
            return
        step_ms = self.config.options.server["simulator_step"]
        phase = self.core.first_phase_ms(cid, step_ms)
        if phase is None:
            return
        self._next_boundary = trio.current_time() + phase / 1000.0 / self.config.time_scale
        self.runtimes[cid].log.info("phase", first_cycle_ms=phase)
        if self._boundary_sleep is not None:
            self._boundary_sleep.cancel()

    def _send(self, out: Send) -> None:
        if out.client is None:
            self._init_sock.sendto(out.data, out.addr)
            return
        rt = self.runtimes.get(out.client)
        if rt is None or rt.closed:
            return
        if self._outbox is not None:
            self._outbox.append((rt, out.data))
        else:
            self._send_now(rt, out.data)

    def _send_now(self, rt: Runtime, data: bytes) -> None:
        if rt.closed:
            return
        try:
            rt.sock.send(data)
        except OSError as exc:
            self._close(rt.client_id, f"send failed: {exc.strerror or exc}")

    def _close(self, cid: int, reason: str) -> None:
        """The shell found the client gone (a receive or a send failed)."""
        self._handle(self.core.close_client(cid, reason))

    def _closed_socket(self, out: Closed) -> None:
        rt = self.runtimes.get(out.client)
        if rt is None or rt.closed:
            return
        rt.closed = True
        rt.log.warning("client gone", reason=out.reason)
        self._flush_log()
        if rt.scope is not None:
            rt.scope.cancel()  # its receive loop closes the socket
        if self.config.clock == "synch":
            self._check_all_done()

    # -- sockets ---------------------------------------------------------------------------

    async def _init_port_loop(self) -> None:
        while True:
            for data, addr in await self._init_sock.recvfrom_batch(RECV_SIZE):
                try:
                    self._handle(self.core.receive_init_port(addr, data))
                except Exception:  # one datagram never ends the daemon
                    log.exception("init port datagram failed", addr=f"{addr[0]}:{addr[1]}",
                                  data=data[:200].decode("latin-1"))  # fmt: skip

    async def _client_loop(self, rt: Runtime) -> None:
        with trio.CancelScope() as scope:
            rt.scope = scope
            if self._synch is not None and self._synch.polls:
                # synch mode: the clock loop reads this socket; this task only holds it
                # open until the client is closed
                with self._synch.registered(rt):
                    await trio.sleep_forever()
            else:
                while not rt.closed:
                    try:
                        batch = await rt.sock.recv_stamped_batch(RECV_SIZE)
                    except OSError as exc:  # ECONNREFUSED: the agent's port is gone
                        self._vanished(rt, exc)
                        break
                    for data, age in batch:
                        self._receive(rt, data, age)
                        if rt.closed:
                            break
        rt.sock.close()

    def _receive(self, rt: Runtime, data: bytes, age: float = 0.0) -> None:
        """One datagram from a client's port; ``age``: seconds since it arrived (kernel
        stamp), where the socket stamps arrivals."""
        mon = self.core.monitors.get(rt.client_id)
        if mon is not None:
            self._handle(self.core.receive_monitor(mon.id, mon.addr, data))
            return
        client = self.core.clients[rt.client_id]
        try:
            received = self.core.receive_dedicated(rt.client_id, client.addr, data)
            self._handle(received)
            if received.first_answer and self._phase is not None:
                self._phase_answer(rt, trio.current_time() - age)
        except Exception as exc:  # ends that client (its sequence incomplete), not the daemon
            rt.log.exception("datagram failed", cycle=self.core.cycle, data=data[:200].decode("latin-1"))
            self._close(rt.client_id, f"internal error: {exc!r}"[:200])

    def _handle(self, received) -> None:
        if received.records:
            self.records.take(received.records)
        self._apply(received.outputs)
        if received.notes:
            self._note(received.notes)
        if received.done and self.config.clock == "synch":
            self._check_all_done()

    def _phase_answer(self, rt: Runtime, arrived: float) -> None:
        """The cycle's first body command from a lone expert under recorded timing: when it
        arrived against when it came in the recording (:class:`~fakeserver.core.phase.PhaseLock`)."""
        if len(self.core.live) != 1 or self._cycle_start is None:
            return
        problem = self.core.presented_facts(rt.client_id)
        if problem is None or problem.answer_offset_ms is None:
            return
        live_ms = (arrived - self._cycle_start) * 1000.0 * self.config.time_scale
        before = self._phase.state
        shift = self._phase.add(live_ms, problem.answer_offset_ms)
        if shift:
            self._phase_shift_s += shift / 1000.0 / self.config.time_scale
            rt.log.info("phase shift", cycle=self.core.cycle, shift_ms=round(shift, 2), lock=self._phase.state.value)
        elif self._phase.state != before:
            rt.log.info("phase lock", cycle=self.core.cycle, lock=self._phase.state.value)

    def _vanished(self, rt: Runtime, exc: OSError) -> None:
        """A receive found the agent's port gone (ECONNREFUSED)."""
        self._close(rt.client_id, f"vanished ({exc.strerror or exc})")

    # -- the clock -------------------------------------------------------------------------

    async def _clock_loop(self) -> None:
        if self.config.clock == "synch":
            await self._synch_loop()
        else:
            await self._realtime_loop()

    def _begin_cycle(self, k: int):
        """Close the last cycle and present this one. Every client's sense_body (the head)
        is sent before the rest of the cycle is even made: with 22 clients presenting, the
        sees and hears take as long again, and the heads' time on the wire should not wait
        for them (nor vary with them)."""
        head = self.core.begin_cycle_heads(k, _time.time())
        self.records.take(head.records)
        self._apply(head.sends)
        self._note(head.notes)
        rest = self.core.cycle_rest(k)
        self._apply(rest.sends)
        return rest

    async def _realtime_loop(self) -> None:
        step = self.config.step_s
        scale = self.config.time_scale
        # each boundary is the one before plus the cycle's length: ``simulator_step``, or as
        # long as the recorded cycle shown (rcssserver's real cycles run about 1% long, and
        # an agent's own timer drifts against them); sums of exact floats, no drift
        boundary = trio.current_time()
        k = 0
        while True:
            boundary = await self._sleep_to_boundary(boundary)
            if self.held:
                await self._until_released()
                boundary = trio.current_time()  # no burst of missed cycles
            late = trio.current_time() - boundary
            self._cycle_start = boundary
            cycle = self._begin_cycle(k)
            # how late the cycle started, and how long presenting it took (ms), for status
            self.timing.add(late * 1000.0, (trio.current_time() - boundary) * 1000.0)
            self._flush_log()
            for offset, cid, kind, index in cycle.later:
                await sleep_until_precisely(boundary + offset / 1000.0 / scale, self.config.spin)
                message = self.core.later_message(cid, kind, index)
                if message is not None:
                    self._send(message)
            length = step if cycle.length_ms is None else cycle.length_ms / 1000.0 / scale
            boundary += length + self._phase_shift_s
            self._phase_shift_s = 0.0
            k += 1

    async def _sleep_to_boundary(self, boundary: float) -> float:
        """Sleep until the boundary, or until the one :meth:`_rephase` set; returns it."""
        while True:
            if self._next_boundary is not None:
                boundary, self._next_boundary = self._next_boundary, None
            with trio.CancelScope() as scope:
                self._boundary_sleep = scope
                await sleep_until_precisely(boundary, self.config.spin)
            self._boundary_sleep = None
            if not scope.cancelled_caught:
                return boundary

    async def _synch_loop(self) -> None:
        k = 0
        yielded = _time.perf_counter()
        while True:
            if self.held:
                await self._until_released()
            if not self.core.started or not self.core.live:
                # rcssserver sleeps 50 ms per cycle before kick-off; with nobody to wait
                # for we do the same rather than spin
                await trio.sleep(0.05)
            synch = self._synch
            synch.read_ready()  # what came since (while idle, say) counts in the cycle ending
            synch.new_cycle()
            # the cycle's datagrams are made first and sent back to back: an agent woken by
            # its sense_body then finds its see and (think) queued, rather than going back to
            # sleep between them (each wake-up of a sleeping CPU costs both sides)
            self._outbox = []
            cycle = self._begin_cycle(k)
            for _offset, cid, kind, index in cycle.later:
                message = self.core.later_message(cid, kind, index)
                if message is not None:
                    self._send(message)
            for c in list(self.core.live):
                think = self.core.think(c.id)
                if think is not None:
                    self._send(think)
            outbox, self._outbox = self._outbox, None
            for rt, data in outbox:
                self._send_now(rt, data)
            self._flush_log()
            if not synch.spin_for_done(self.config.synch_spin):
                await synch.wait_for_done()
                yielded = _time.perf_counter()
            elif _time.perf_counter() - yielded > 0.001:
                # the spin never yields: let the control socket and the init port in
                await trio.lowlevel.checkpoint()
                yielded = _time.perf_counter()
            k += 1

    def _read_client(self, rt: Runtime) -> None:
        """Every datagram queued on one client's socket, handled in order."""
        try:
            batch = rt.sock.recv_ready(RECV_SIZE)
        except OSError as exc:  # the error is the socket's once: report it here
            self._vanished(rt, exc)
            return
        for data in batch:
            self._receive(rt, data)
            if rt.closed:
                break

    def _check_all_done(self) -> None:
        if self._synch is not None:
            self._synch.check_all_done()

    # -- records ---------------------------------------------------------------------------

    def _flush_log(self) -> None:
        """The pending records written (:class:`~.records.CaseLogKeeper`); a case log that
        does not take them holds the clock and is tried again until it does."""
        if self.records.flush() and self._nursery is not None:
            self._nursery.start_soon(self.records.retry, self._wake)

    # -- status and waiting --------------------------------------------------------------------

    def status(self, feeds: str = "all") -> dict:
        return status_of(self, feeds)

    async def wait(self, sequence: str | None = None, timeout: float | None = None) -> dict:
        """Until the sequence (every feed with that id), or every feed, is done or incomplete."""
        return await wait_for_feeds(self.queue, lambda: self._changed, sequence, timeout)
