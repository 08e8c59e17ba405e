"""``fakeserver serve``: the trio UDP daemon, a thin shell around :class:`ServerCore`.

Sockets: the init port (``--port``, 6000) and, for every client, its own UDP socket on an
ephemeral port, ``connect()``-ed to the client like rcssserver's, so that every reply after
init comes from it and strangers' datagrams never reach us.

Clock modes, each a clock object with its own loop and its own way of reading the clients'
sockets (the mode is told once, when the daemon is made):

* ``realtime`` (:class:`~.realtime.RealtimeClock`): a cycle every ``simulator_step`` (100 ms,
  divided by ``--time-scale``), cycle boundaries computed from one monotonic start; the core's
  cycle is sent at each boundary, what is due later in it at its offset (classic sees at
  rcssserver's 37.5 ms visual checks, or where the recording had them); a task per client
  reads its socket.
* ``synch`` (:class:`~.synch.SynchClock`): ``server::synch_mode``: each cycle sends the core's
  cycle, the classic sees due in it, then ``(think)``, and goes on as soon as every client sent
  ``(done)``, after 1250 ms at most; the clock loop reads the sockets itself.

What a cycle sends, and what the case log records, is the core's (:mod:`fakeserver.core`);
this module owns the sockets, the clock, the case log file and the structured log.
"""

from __future__ import annotations

import gc
import time as _time

import structlog
import trio

from sequences.cases.caselog import CaseLogWriter

from ..core.feeding import Feed
from ..core.servercore import (
    Closed,
    Opened,
    Send,
    SequenceStarted,
    ServerCore,
)
from .clock import Clock
from .compiling import Compiler
from .config import Runtime, ServeConfig
from .gamelogs import GameLogFollower
from .notes import log_notes
from .realtime import RealtimeClock
from .records import CaseLogKeeper
from .status import CycleTiming, status_of, wait_for_feeds
from .synch import SynchClock
from .udp import UdpSocket, listen

__all__ = ["ServeConfig", "FakeServer"]

log = structlog.get_logger("fakeserver")

RECV_SIZE = 65536  # larger than rcssserver's 8192 buffer: the codec cuts as rcssserver does


class FakeServer:
    def __init__(self, config: ServeConfig) -> None:
        self.config = config
        self.core = ServerCore(
            options=config.options,
            place=config.place,
            as_observed=config.as_observed,
            silence_report=config.silence_report,
            relay_say=config.relay_say,
            seed=config.seed,
            settle_cycles=1 if config.clock == "synch" else 0,
            lead_in_cycles=config.lead_in,
            # synch mode: each client's cycles its own, unless they share one game
            independent=config.clock == "synch" and not config.relay_say,
        )
        self.core.follow(config.monitor_follow)
        #: the case log: records of closed cycles and ended sequences, written in order once
        #: the cycle's datagrams are out (the agent's time, not its wait); while the file
        #: does not take them the clock is held (:attr:`held`)
        self.records = CaseLogKeeper(
            # a case log removed under the daemon is made again within half a second
            CaseLogWriter(config.case_log, config.files, recheck_s=0.5), self.core, config.caselog_retry_s
        )
        #: the game logs' worker (``--game-log``), which follows the case log
        self.gamelogs = None
        if config.game_log is not None:
            if config.case_log is None:
                raise OSError("--game-log follows the case log: give --case-log too")
            params = self.core.monitor_params()
            self.gamelogs = GameLogFollower(
                config.case_log, config.game_log, params, config.game_log_version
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
        #: the clock loop and its way of reading the clients' sockets: the one place the
        #: mode is told (:mod:`.synch`, :mod:`.realtime`)
        self.clock: Clock = SynchClock(self) if config.clock == "synch" else RealtimeClock(self)

    # -- running ---------------------------------------------------------------------------

    async def serve(self, *, task_status=trio.TASK_STATUS_IGNORED) -> None:
        sock = listen(self.config.host, self.config.port)
        self._init_sock = sock
        self.port = sock.getsockname()[1]
        if self.compiler is not None:
            self.compiler.start()
        if self.gamelogs is not None:
            self.gamelogs.start()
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
                nursery.start_soon(self.clock.run)
                task_status.started(self.port)
        finally:
            sock.close()
            for rt in self.runtimes.values():
                rt.sock.close()
            self.records.take(self.core.shutdown_records())
            self.records.close()
            if self.gamelogs is not None:
                self.gamelogs.close()  # after the case log's last records
            if self.compiler is not None:
                self.compiler.close()
            self.clock.close()

    def enqueue(self, feeds: list[Feed]) -> list[dict]:
        """Queue prepared feeds. What they hold lives as long as the feed and holds no
        cycles, so it is moved out of the garbage collector's sight (``gc.freeze``: frozen
        objects are still freed by their reference counts when a feed is retired): a full
        collection then scans only what the cycles make, not every problem fed (nor the
        modules), and does not stall a cycle. A feed held as lines adds bytes, which the
        collector does not track anyway."""
        fed = self.core.enqueue(feeds)
        gc.freeze()
        return fed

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

    async def until_released(self) -> None:
        while self.held:
            await self._resume.wait()

    # -- applying what the core returns ------------------------------------------------------

    def _apply(self, outputs) -> None:
        for out in outputs:
            if type(out) is Send:
                self.send(out)
            elif type(out) is Opened:
                self._open(out)
            elif type(out) is Closed:
                self._closed_socket(out)

    def _note(self, notes) -> None:
        """The core's notes, as log lines (and wake-ups for whoever waits on feeds); a
        sequence's start to the game logs' worker."""
        if self.gamelogs is not None:
            for n in notes:
                if type(n) is SequenceStarted:
                    self.gamelogs.sequence(n.sequence, n.team)
        if log_notes(notes, self.runtimes, log):
            self._changed.set()
            self._changed = trio.Event()

    def _open(self, out: Opened) -> None:
        sock = UdpSocket(self.config.host, 0)
        sock.connect(out.addr)
        if self.clock.stamps_arrivals:
            sock.stamp_arrivals()
        if out.slot is None:  # a monitor
            bound = log.bind(client=out.client, monitor=out.monitor)
        else:
            bound = log.bind(
                client=out.client,
                team=out.slot.team,
                side=out.slot.side,
                unum=out.slot.unum,
                version=out.slot.version,
            )
        rt = Runtime(out.client, sock, bound, out.addr, monitor=out.slot is None)
        self.runtimes[out.client] = rt
        bound.info("connected", addr=f"{out.addr[0]}:{out.addr[1]}", port=sock.getsockname()[1])
        self._nursery.start_soon(self._client_loop, rt)
        if out.slot is not None:
            self.clock.opened(out.client)
            self.clock.rephase(out.client)

    def send(self, out: Send) -> None:
        if out.client is None:
            self._init_sock.sendto(out.data, out.addr)
            return
        rt = self.runtimes.get(out.client)
        if rt is None or rt.closed:
            return
        self.clock.send(rt, out.data)

    def send_now(self, rt: Runtime, data: bytes) -> None:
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
        self.flush_log()
        if rt.scope is not None:
            rt.scope.cancel()  # its receive loop closes the socket
        self.clock.client_gone(out.client)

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
            await self.clock.read_client(rt)
        rt.sock.close()

    def receive(self, rt: Runtime, data: bytes, arrived: float | None = None):
        """One datagram from a client's port (``arrived``: when, by the kernel's stamp);
        returns the core's :class:`Received` (None for a monitor's, or where it failed)."""
        if rt.monitor:
            self._handle(self.core.receive_monitor(rt.client_id, rt.addr, data))
            return None
        try:
            received = self.core.receive_dedicated(rt.client_id, rt.addr, data, arrived)
            self._handle(received)
            return received
        except Exception as exc:  # ends that client (its sequence incomplete), not the daemon
            rt.log.exception("datagram failed", cycle=self.core.view().cycle, data=data[:200].decode("latin-1"))
            self._close(rt.client_id, f"internal error: {exc!r}"[:200])
            return None

    async def receive_as_they_arrive(self, rt: Runtime, first_answer=None) -> None:
        """A client's datagrams handled as they arrive, until it is closed or its port is
        gone; ``first_answer(rt, arrived)`` is told when the cycle's first answer came."""
        while not rt.closed:
            try:
                batch = await rt.sock.recv_stamped_batch(RECV_SIZE)
            except OSError as exc:  # ECONNREFUSED: the agent's port is gone
                self.vanished(rt, exc)
                return
            for data, age in batch:
                arrived = trio.current_time() - age
                received = self.receive(rt, data, arrived)
                if first_answer is not None and received is not None and received.first_answer:
                    first_answer(rt, arrived)
                if rt.closed:
                    break

    def _handle(self, received) -> None:
        if received.records:
            self.records.take(received.records)
        self._apply(received.outputs)
        if received.notes:
            self._note(received.notes)
        if received.done:
            self.clock.client_done(received.client)

    def vanished(self, rt: Runtime, exc: OSError) -> None:
        """A receive found the agent's port gone (ECONNREFUSED)."""
        self._close(rt.client_id, f"vanished ({exc.strerror or exc})")

    # -- the clock -------------------------------------------------------------------------

    def begin_cycle(self, k: int, timed: bool = False):
        """Close the last cycle and present this one. Every client's sense_body (the head)
        is sent before the rest of the cycle is even made: with 22 clients presenting, the
        sees and hears take as long again, and the heads' time on the wire should not wait
        for them (nor vary with them). ``timed`` (real time): the core is told when the
        rest went out (a held problem's answer comes a little after its see)."""
        head = self.core.begin_cycle_heads(k, _time.time())
        self.records.take(head.records)
        self._apply(head.sends)
        self._note(head.notes)
        rest = self.core.cycle_rest(k, trio.current_time() if timed else None)
        self._apply(rest.sends)
        return rest

    def begin_client_cycle(self, cid: int):
        """One client's cycle on its own (synch mode, every client in a game of its own):
        its last cycle closed, the next one made and sent, back to back from the client's
        socket (a monitor's show through :meth:`send`), its records taken."""
        cycle = self.core.begin_client_cycle(cid, _time.time())
        if cycle.records:
            self.records.take(cycle.records)
        rt = self.runtimes.get(cid)
        for out in cycle.sends:
            if out.client != cid or rt is None:
                self.send(out)
                continue
            if rt.closed:
                break
            try:
                rt.sock.send(out.data)
            except OSError as exc:
                self._close(cid, f"send failed: {exc.strerror or exc}")
                break
        if cycle.notes:
            self._note(cycle.notes)
        return cycle

    def read_client(self, rt: Runtime) -> None:
        """Every datagram queued on one client's socket, handled in order."""
        try:
            batch = rt.sock.recv_ready(RECV_SIZE)
        except OSError as exc:  # the error is the socket's once: report it here
            self.vanished(rt, exc)
            return
        for data in batch:
            self.receive(rt, data)
            if rt.closed:
                break

    def read_one(self, rt: Runtime) -> None:
        """One datagram of a client's socket, handled (readiness said one is queued)."""
        try:
            data = rt.sock.recv_one(RECV_SIZE)
        except OSError as exc:
            self.vanished(rt, exc)
            return
        if data is not None:
            self.receive(rt, data)

    # -- records ---------------------------------------------------------------------------

    def flush_log(self) -> None:
        """The pending records written (:class:`~.records.CaseLogKeeper`); a case log that
        does not take them holds the clock and is tried again until it does."""
        if self.records.flush() and self._nursery is not None:
            self._nursery.start_soon(self.records.retry, self._wake)

    # -- status and waiting --------------------------------------------------------------------

    def status(self, feeds: str = "all") -> dict:
        return status_of(self, feeds)

    async def wait(
        self, sequence: str | None = None, timeout: float | None = None, summaries: bool = True
    ) -> dict:
        """Until the sequence (every feed with that id), or every feed, is done or incomplete."""
        return await wait_for_feeds(self.core, lambda: self._changed, sequence, timeout, summaries)
