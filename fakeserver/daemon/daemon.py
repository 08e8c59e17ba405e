"""``fakeserver serve``: the trio UDP daemon, a thin shell around :class:`ServerCore`.

Sockets: the init port (``--port``, 6000) and, for every client, its own UDP socket on an
ephemeral port, ``connect()``-ed to the client like rcssserver's, so that every reply after
init comes from it and strangers' datagrams never reach us.

Clock modes:

* ``realtime``: a cycle every ``simulator_step`` (100 ms, divided by ``--time-scale``), cycle
  boundaries computed from one monotonic start; sense_body at each boundary, then hear, then
  synch-see see; classic sees at rcssserver's 37.5 ms visual checks within the cycle.
* ``synch``: ``server::synch_mode``: each cycle sends sense_body, hear, the sees due in the
  cycle, then ``(think)``, and goes on as soon as every client sent ``(done)``, after 1250 ms
  at most.

Per cycle and client: the case of the previous cycle is logged, the next problem of the
client's sequence is presented (or the idle scene: the player at its initial place before
kick-off), and the referee's play mode is sent whenever it differs from what the agent last
heard.
"""

from __future__ import annotations

import collections
import gc
import math
import time as _time

import attrs
import structlog
import trio

from sequences.field import initial_position, see_from
from sequences.problem import Problem
from sequences.scene import BodySense

from ..bridge.render import hear_event, sense_body_event
from ..core.clock import ViewClock, visual_checks_in_cycle
from ..core.feeding import Feed, FeedQueue, see_tail
from ..core.options import RcssOptions, parse_rcss_options
from ..core.servercore import Client, Closed, Opened, Send, ServerCore
from ..core.session import SessionState
from ..protocol import (
    BODY_COMMANDS,
    Hear,
    SenseBodyTemplate,
    Think,
    format_command,
    format_sense_body,
    play_mode_of,
)
from .caselog import CaseLog
from .udp import UdpSocket

__all__ = ["ServeConfig", "FakeServer"]

log = structlog.get_logger("fakeserver")

#: rcssserver's synch-mode wait for (done): 25 * 50 ms
SYNCH_MAX_WAIT = 1.25
#: seconds before a realtime boundary from which the clock waits without yielding
HARD_SPIN = 0.0002
RECV_SIZE = 65536  # larger than rcssserver's 8192 buffer: the codec cuts as rcssserver does


@attrs.frozen
class ServeConfig:
    host: str = "127.0.0.1"
    port: int = 6000
    clock: str = "realtime"  # realtime | synch
    time_scale: float = 1.0
    case_log: str | None = None
    options: RcssOptions = attrs.Factory(lambda: parse_rcss_options([]))
    #: place inits at the side and unum of the observed player of the next queued sequence
    as_observed: bool = False
    #: (side, unum) for the first inits, in order (``--place l:7``); then rcssserver's order
    place: tuple[tuple[str, int], ...] = ()
    #: report a client after this many cycles in a row without a body command
    silence_report: int = 50
    seed: int = 0
    #: seconds before a cycle boundary at which the clock stops sleeping and yields instead
    #: (epoll wakes up to 1 ms late); 0 with a virtual clock
    spin: float = 0.0015
    #: synch mode: seconds to read the clients' sockets without yielding before waiting
    synch_spin: float = 0.0002

    @property
    def step_s(self) -> float:
        return self.options.server["simulator_step"] / 1000.0 / self.time_scale


@attrs.define
class Runtime:
    """The daemon's side of one client."""

    client: Client
    sock: object
    view_clock: ViewClock = attrs.Factory(ViewClock)
    heard_mode: str = "before_kick_off"
    feed: Feed | None = None
    presenting: tuple[Feed, int] | None = None  # (feed, step) shown this cycle
    commands: list = attrs.Factory(list)  # (raw text, parsed) this cycle
    last_see_tail: str | None = None
    reported_silence: bool = False
    log: object = None
    scope: trio.CancelScope | None = None
    closed: bool = False
    first_body: object | None = None  # the first body command the agent sent this cycle
    think: tuple = (-1, b"")  # (compression level, the (think) datagram)


class FakeServer:
    def __init__(self, config: ServeConfig) -> None:
        self.config = config
        self.core = ServerCore(options=config.options, placement=self._placement)
        self.queue = FeedQueue()
        self.caselog = CaseLog(config.case_log)
        self.runtimes: dict[int, Runtime] = {}
        self.cycle = 0  # cycles run
        self.started = False  # a sequence has started: the wire time counts
        self.paused = False
        self.presented = 0
        self._resume = trio.Event()
        self._changed = trio.Event()  # set whenever a feed changes state
        self._done_event = trio.Event()  # synch mode: every client sent (done)
        self._nursery: trio.Nursery | None = None
        self._init_sock = None
        self.port: int | None = None
        self._wire_time = 0
        self._idle_body = sense_body_event(0, BodySense(capacity=130600.0))
        self._idle_templates: dict = {}
        self._idle_tails: dict = {}
        self._live: list[Runtime] = []  # clients not gone, in connection order
        self._place = list(config.place)
        self.lateness: collections.deque = collections.deque(maxlen=1000)  # last 1000 cycles
        #: log records of closed cycles and ended sequences, written in order once the
        #: cycle's datagrams are out (:meth:`_flush_log`): the agent's time, not its wait
        self._pending_log: list[tuple] = []
        #: synch mode: the cycle's datagrams while they are made, sent together after
        self._outbox: list | None = None

    # -- placement (the operator's choice of side and unum) --------------------------------

    def _placement(self, init):
        """(side, unum, game) for an init: ``--place`` first, then with ``--as-observed`` the
        observed player (and game setup) of the next queued sequence, else rcssserver's."""
        taken = {(rt.client.slot.side, rt.client.slot.unum) for rt in self._live}
        while self._place:
            side, unum = self._place.pop(0)
            if (side, unum) not in taken:
                return side, unum, None
        if not self.config.as_observed:
            return None, None, None
        for feed in self.queue.feeds:
            h = feed.sequence.header
            queued = feed.state == "queued" and feed.client is None
            if queued and h.unum is not None and (h.side, h.unum) not in taken:
                # the expert plays the observed player, in the observed game's setup
                return h.side, h.unum, dict(h.extra).get("game")
        return None, None, None

    # -- running ---------------------------------------------------------------------------

    async def serve(self, *, task_status=trio.TASK_STATUS_IGNORED) -> None:
        sock = UdpSocket(self.config.host, self.config.port)
        self._init_sock = sock
        self.port = sock.getsockname()[1]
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
            self._flush_log()
            self.caselog.close()

    def enqueue(self, feeds: list[Feed]) -> list[Feed]:
        """Queue prepared feeds. What they hold lives as long as the feed and holds no
        cycles, so it is moved out of the garbage collector's sight (``gc.freeze``): a full
        collection then scans only what the cycles make, not every problem fed, and does
        not stall a cycle."""
        for feed in feeds:
            self.queue.enqueue(feed)
        gc.freeze()
        return feeds

    def versions_for(self, feed: Feed) -> set[int]:
        """The protocol versions a feed's see texts are likely needed in: its addressee's,
        else every connected client's, and the observed player's."""
        live = [rt.client.slot for rt in self._live]
        if feed.to is not None:
            live = [s for s in live if (s.team, s.unum) == feed.to] or live
        versions = {s.version for s in live}
        if feed.sequence.header.version is not None:
            versions.add(feed.sequence.header.version)
        return versions

    def shutdown(self) -> None:
        if self._nursery is not None:
            self._nursery.cancel_scope.cancel()

    def pause(self) -> None:
        self.paused = True
        self._resume = trio.Event()

    def resume(self) -> None:
        self.paused = False
        self._resume.set()

    # -- sockets ---------------------------------------------------------------------------

    async def _init_port_loop(self) -> None:
        while True:
            for data, addr in await self._init_sock.recvfrom_batch(RECV_SIZE):
                self._apply(self.core.receive_init_port(addr, data))

    def _apply(self, outputs: list) -> None:
        for out in outputs:
            if isinstance(out, Opened):
                self._open(out)
            elif isinstance(out, Send):
                self._send(out)
            elif isinstance(out, Closed):
                self._closed(out.client, "bye")

    def _open(self, out: Opened) -> None:
        sock = UdpSocket(self.config.host, 0)
        sock.connect(out.addr)
        client = self.core.clients[out.client]
        bound = log.bind(
            client=out.client,
            team=out.slot.team,
            side=out.slot.side,
            unum=out.slot.unum,
            version=out.slot.version,
        )
        rt = Runtime(client, sock, log=bound)
        self.runtimes[out.client] = rt
        self._live.append(rt)
        bound.info("connected", addr=f"{out.addr[0]}:{out.addr[1]}", port=sock.getsockname()[1])
        self._idle_tail(rt)
        self._nursery.start_soon(self._client_loop, rt)

    def _send(self, out: Send) -> None:
        if out.client is None:
            self._init_sock.sendto(out.data, out.addr)
            return
        rt = self.runtimes.get(out.client)
        if rt is not None:
            self._send_raw(rt, out.data)

    async def _client_loop(self, rt: Runtime) -> None:
        with trio.CancelScope() as scope:
            rt.scope = scope
            while rt.client.session.state is not SessionState.GONE:
                try:
                    batch = await rt.sock.recv_batch(RECV_SIZE)
                except OSError as exc:  # ECONNREFUSED: the agent's port is gone
                    self._vanished(rt, exc)
                    break
                for data in batch:
                    self._receive(rt, data)
                    if rt.client.session.state is SessionState.GONE:
                        break
        rt.sock.close()

    def _receive(self, rt: Runtime, data: bytes) -> None:
        was_compressed = rt.client.conn.compression > 0
        outputs = self.core.receive_dedicated(rt.client.id, rt.client.addr, data)
        handled = self.core.last_handled
        self._note_commands(rt, data, was_compressed)
        dg = self.core.last_datagram
        if rt.first_body is None and dg is not None:
            rt.first_body = next((c for c in dg.commands if type(c) in BODY_COMMANDS), None)
        self._apply(outputs)
        if handled is not None and handled.sense_body_requested:
            self._send_sense_body(rt)
        if rt.client.session.done and self.config.clock == "synch":
            self._check_all_done()

    def _note_commands(self, rt: Runtime, data: bytes, compressed: bool) -> None:
        # kept as received; formatted for the log when the record is written
        rt.commands.append((data, compressed, self.core.last_datagram))

    def _vanished(self, rt: Runtime, exc: OSError) -> None:
        """A receive found the agent's port gone (ECONNREFUSED)."""
        self._closed(rt.client.id, f"vanished ({exc.strerror or exc})")

    def _closed(self, cid: int, reason: str) -> None:
        rt = self.runtimes.get(cid)
        if rt is None or rt.closed:
            return
        rt.closed = True
        session = rt.client.session
        if session.state is not SessionState.GONE:
            session.state = SessionState.GONE
        if rt.feed is not None and rt.feed.state == "running":
            rt.feed.state = "incomplete"
            self._end_record(rt.feed, rt, complete=False, reason=reason)
            rt.feed = None
            self._changed.set()
            self._changed = trio.Event()
        rt.presenting = None
        if rt in self._live:
            self._live.remove(rt)
        rt.log.warning("client gone", reason=reason)
        self._flush_log()
        if rt.scope is not None:
            rt.scope.cancel()  # its receive loop closes the socket
        if self.config.clock == "synch":
            self._check_all_done()

    # -- the clock -------------------------------------------------------------------------

    @property
    def wire_time(self) -> int:
        """The cycle number on the wire: 0 until the first sequence starts, then one more
        each cycle (it never goes back, whatever the problems' own times)."""
        return self._wire_time

    async def _clock_loop(self) -> None:
        if self.config.clock == "synch":
            await self._synch_loop()
        else:
            await self._realtime_loop()

    async def _realtime_loop(self) -> None:
        step = self.config.step_s
        scale = self.config.time_scale
        start = trio.current_time()
        k = 0
        while True:
            await _sleep_until_precisely(start + k * step, self.config.spin)
            if self.paused:
                await self._resume.wait()
                start = trio.current_time() - k * step  # no burst of missed cycles
            late = trio.current_time() - (start + k * step)
            classic = self._begin_cycle(k)
            # how late the cycle started, and how long presenting it took (ms), for status
            self.lateness.append((late * 1000.0, (trio.current_time() - start - k * step) * 1000.0))
            self._flush_log()
            for offset, rt in self._classic_sees(k, classic):
                await _sleep_until_precisely(
                    start + k * step + offset / 1000.0 / scale, self.config.spin
                )
                self._send_see(rt)
            k += 1

    async def _synch_loop(self) -> None:
        k = 0
        yielded = _time.perf_counter()
        while True:
            if self.paused:
                await self._resume.wait()
            if not self.started or not self._active():
                # rcssserver sleeps 50 ms per cycle before kick-off; with nobody to wait
                # for we do the same rather than spin
                await trio.sleep(0.05)
            self._done_event = trio.Event()
            # the cycle's datagrams are made first and sent back to back: an agent woken by
            # its sense_body then finds its see and (think) queued, rather than going back to
            # sleep between them (each wake-up of a sleeping CPU costs both sides)
            self._outbox = []
            classic = self._begin_cycle(k)
            for _offset, rt in self._classic_sees(k, classic):
                self._send_see(rt)
            for rt in self._active():
                self._send_raw(rt, self._think(rt))
            outbox, self._outbox = self._outbox, None
            for rt, data in outbox:
                self._send_now(rt, data)
            self._flush_log()
            if not self._spin_for_done(self.config.synch_spin):
                with trio.move_on_after(SYNCH_MAX_WAIT):
                    await self._done_event.wait()
                yielded = _time.perf_counter()
            elif _time.perf_counter() - yielded > 0.001:
                # the spin never yields: let the control socket and the init port in
                await trio.lowlevel.checkpoint()
                yielded = _time.perf_counter()
            k += 1

    @staticmethod
    def _think(rt: Runtime) -> bytes:
        """``(think)`` as this client's datagram (made again only when compression changes)."""
        level, data = rt.think
        if level != rt.client.conn.compression:
            level = rt.client.conn.compression
            data = rt.client.conn.send(Think())
            rt.think = (level, data)
        return data

    def _spin_for_done(self, seconds: float) -> bool:
        """Read the clients' sockets without yielding until every client sent (done) or
        ``seconds`` passed: an agent that answers at once is served without a trip through
        the scheduler (rcssserver with ``synch_micro_sleep=0`` spins the same way). True if
        every client is done."""
        waiting = [rt for rt in self._active() if not rt.client.session.done]
        if not waiting:
            return True
        deadline = _time.perf_counter() + seconds
        while True:
            for rt in waiting:
                try:
                    batch = rt.sock.recv_ready(RECV_SIZE)
                except OSError as exc:  # the error is the socket's once: report it here
                    self._vanished(rt, exc)
                    continue
                for data in batch:
                    self._receive(rt, data)
            waiting = [rt for rt in waiting if not rt.client.session.done and not rt.closed]
            if not waiting:
                return True
            if _time.perf_counter() >= deadline:
                return False

    def _classic_sees(self, k: int, classic: list[Runtime]) -> list[tuple[float, Runtime]]:
        """(offset ms, client) of this cycle's classic sees, in time order: at the visual
        checks where the agent's view mode makes one due, or, for recorded timing, at the
        problem's own offset."""
        checks = visual_checks_in_cycle(k)
        out = []
        for rt in classic:
            problem = self._problem(rt)
            if self._timing_follows(rt):
                s = rt.client.session
                out += [
                    (t, rt)
                    for t in rt.view_clock.sees_in_cycle(k, False, s.view_width, s.view_quality)
                ]
            elif problem is not None and problem.scene.objects is not None:
                offset = problem.see_offset_ms if problem.see_offset_ms is not None else checks[0]
                out.append((offset, rt))
        out.sort(key=lambda item: item[0])
        return out

    def _active(self) -> list[Runtime]:
        return self._live

    def _check_all_done(self) -> None:
        if all(rt.client.session.done for rt in self._active()):
            self._done_event.set()

    def _begin_cycle(self, k: int) -> list[Runtime]:
        """Close the last cycle, present this one. Returns the clients that get classic sees
        at this cycle's visual checks."""
        self.cycle = k
        for rt in [rt for rt in self._live if rt.client.session.state is SessionState.GONE]:
            self._closed(rt.client.id, "replaced by a reconnect")  # taken over by a new address
        for rt in self._active():
            self._close_cycle(rt)
        for rt in self._active():
            self._advance(rt)
        if self.started:  # from the first sequence on, one more each cycle: 1, 2, ...
            self._wire_time += 1
        # every client's sense_body first, then the rest of the cycle's messages: the time a
        # sense_body leaves does not depend on how much the clients before it were sent
        active = list(self._active())
        for rt in active:
            self._present_head(rt)
        classic = []
        for rt in active:
            self._present_rest(rt)
            if not rt.client.session.synch_see:
                classic.append(rt)
        self.core.time = self.wire_time
        return classic

    def _close_cycle(self, rt: Runtime) -> None:
        executed = rt.client.session.new_cycle()
        body, rt.first_body = rt.first_body, None
        commands, rt.commands = rt.commands, []
        if rt.presenting is not None:
            feed, step = rt.presenting
            problem = feed.problems[step]
            # the record is built when written: what it needs, as of now
            self._pending_log.append(
                (
                    "case",
                    (rt.client.slot, feed, step, problem, commands, body, executed),
                    self.wire_time,
                    _time.time(),
                )
            )
            feed.presented += 1
            self.presented += 1
            rt.presenting = None
            if feed.step >= len(feed.problems) and feed.state == "running":
                feed.state = "done"
                self._end_record(feed, rt, complete=True)
                rt.feed = None
                rt.client.session.transition("end_sequence")
                self._changed.set()
                self._changed = trio.Event()
        session = rt.client.session
        if (
            session.silent_cycles >= self.config.silence_report
            and not rt.reported_silence
            and rt.feed
        ):
            rt.reported_silence = True
            rt.log.warning("silent", cycles=session.silent_cycles, cycle=self.cycle)
        elif session.silent_cycles == 0:
            rt.reported_silence = False

    def _advance(self, rt: Runtime) -> None:
        if rt.feed is None:
            slot = rt.client.slot
            feed = self.queue.take_for(slot.team, slot.unum)
            if feed is None:
                return
            feed.state = "running"
            feed.client = rt.client.id
            rt.feed = feed
            rt.client.session.transition("start_sequence")
            rt.last_see_tail = None
            if not self.started:
                self.started = True
            rt.log.info(
                "sequence start", sequence=feed.id, problems=len(feed.problems), cycle=self.cycle
            )
            self._changed.set()
            self._changed = trio.Event()
        feed = rt.feed
        rt.presenting = (feed, feed.step)
        feed.step += 1

    # -- presenting --------------------------------------------------------------------------

    def _problem(self, rt: Runtime) -> Problem | None:
        if rt.presenting is None:
            return None
        feed, step = rt.presenting
        return feed.problems[step]

    def _timing_follows(self, rt: Runtime) -> bool:
        return rt.feed is None or rt.feed.sequence.header.timing == "follow"

    def _present_head(self, rt: Runtime) -> None:
        """The referee's play mode where it changed, and the sense_body."""
        problem = self._problem(rt)
        t = self.wire_time
        mode = problem.play_mode if problem is not None else rt.heard_mode
        if (
            problem is not None
            and rt.presenting[1] == 0
            and rt.feed.sequence.header.start_play_mode
        ):
            mode = rt.feed.sequence.header.start_play_mode
        rt.client.play_mode = mode
        rt.client.ball_dist = (
            rt.presenting[0].ball_dist(rt.presenting[1]) if problem is not None else None
        )
        if mode != rt.heard_mode:
            # unless the problem's own hear announces it (rcssserver's goal_l_2 for goal_l)
            announced = problem is not None and any(
                h.sender == "referee" and play_mode_of(h.message) == mode
                for h in problem.scene.heard
            )
            if not announced:
                self._send_event(rt, Hear(t, "referee", mode))
            rt.heard_mode = mode
        self._send_sense_body(rt)

    def _present_rest(self, rt: Runtime) -> None:
        """What follows the sense_body: replies due after it, the problem's hears, and the
        see for synch-see players."""
        problem = self._problem(rt)
        t = self.wire_time
        client = rt.client
        for event in client.after_sense_body:
            self._send_event(rt, attrs.evolve(event, time=t))
        client.after_sense_body.clear()
        if problem is not None:
            for h in problem.scene.heard:
                self._send_event(rt, hear_event(t, h))
        session = client.session
        if session.synch_see:
            if self._timing_follows(rt):
                if rt.view_clock.sees_in_cycle(
                    self.cycle, True, session.view_width, session.view_quality
                ):
                    self._send_see(rt)
            elif problem is not None and problem.scene.objects is not None:
                self._send_see(rt)

    def _send_sense_body(self, rt: Runtime) -> None:
        version = rt.client.slot.version
        if rt.presenting is not None:
            feed, step = rt.presenting
            if not self._timing_follows(rt):  # as recorded
                event = attrs.evolve(feed.base_sense_body(step), time=self.wire_time)
                self._send_raw(rt, rt.client.conn.send_text(format_sense_body(event, version)))
                return
            template = feed.sense_body_template(step, version)
        else:
            template = self._idle_templates.get(version)
            if template is None:
                template = SenseBodyTemplate.of(self._idle_body, version)
                self._idle_templates[version] = template
        # the counters, view mode and focus as the player's own commands left them
        text = rt.client.session.sense_body_text(template, self.wire_time)
        self._send_raw(rt, rt.client.conn.send_text(text))

    def _send_see(self, rt: Runtime) -> None:
        client = rt.client
        version = client.slot.version
        low = client.session.view_quality == "low"
        tail = None
        if rt.presenting is not None:
            feed, step = rt.presenting
            tail = feed.tail(step, version, low)
            if tail is None:  # no see in this problem: the world as last shown
                tail = rt.last_see_tail
            else:
                rt.last_see_tail = tail
        if tail is None:
            tail = self._idle_tail(rt)
        self._send_raw(rt, client.conn.send_text(f"(see {self.wire_time}{tail}"))

    def _idle_tail(self, rt: Runtime) -> str:
        """What a player standing at its initial place sees (by side, unum, version and view
        cone; made when it connects, not in the first cycle: 22 of them cost milliseconds)."""
        slot = rt.client.slot
        synch_see = rt.client.session.synch_see
        key = (slot.side, slot.unum, slot.version, synch_see)
        tail = self._idle_tails.get(key)
        if tail is None:
            x, y = initial_position(slot.side, slot.unum)
            objects = see_from(x, y, version=slot.version, synch_see=synch_see)
            tail = self._idle_tails[key] = see_tail(objects, slot.version)
        return tail

    def _send_event(self, rt: Runtime, event) -> None:
        self._send_raw(rt, rt.client.conn.send(event))

    def _send_raw(self, rt: Runtime, data: bytes) -> None:
        if self._outbox is not None:
            self._outbox.append((rt, data))
        else:
            self._send_now(rt, data)

    def _send_now(self, rt: Runtime, data: bytes) -> None:
        if rt.client.session.state is SessionState.GONE:
            return
        try:
            rt.sock.send(data)
        except OSError as exc:
            self._closed(rt.client.id, f"send failed: {exc.strerror or exc}")

    # -- records ---------------------------------------------------------------------------

    @staticmethod
    def _case_record(
        slot, feed: Feed, step: int, problem: Problem, commands, body, executed, cycle, wall
    ) -> dict:
        return {
            "kind": "case",
            "sequence": feed.id,
            "feed": feed.number,
            "step": step,
            "role": problem.role,
            "cycle": cycle,
            "time": problem.time,
            "client": {
                "team": slot.team,
                "side": slot.side,
                "unum": slot.unum,
                "version": slot.version,
            },
            "commands": [_command_record(*c) for c in commands],
            "action": action_record(body),
            # whether rcssserver's rules ran it (a move in play_on, a second body command... do not)
            "executed": body is not None and executed is body,
            "answer": None
            if problem.answer is None
            else {"name": problem.answer.name, "args": list(problem.answer.args)},
            "wall": round(wall, 6),
        }

    def _end_record(
        self, feed: Feed, rt: Runtime, complete: bool, reason: str | None = None
    ) -> None:
        record = {
            "kind": "sequence_end",
            "sequence": feed.id,
            "feed": feed.number,
            "complete": complete,
            "presented": feed.presented,
            "problems": len(feed.problems),
            "reason": reason,
            "client": {"team": rt.client.slot.team, "unum": rt.client.slot.unum},
        }
        self._pending_log.append(("end", record, None, None))
        (rt.log.info if complete else rt.log.warning)(
            "sequence end",
            sequence=feed.id,
            complete=complete,
            presented=feed.presented,
            cycle=self.cycle,
        )

    def _flush_log(self) -> None:
        """Write the pending records in order: each case flushed, the file fsync'ed after a
        sequence's end."""
        pending, self._pending_log = self._pending_log, []
        for kind, record, cycle, wall in pending:
            if kind == "case":
                feed, step = record[1], record[2]
                self.caselog.append_with(
                    self._case_record(*record, cycle, wall), "problem", feed.problem_json(step)
                )
            else:
                self.caselog.append(record)
                self.caselog.sync()

    # -- status and waiting --------------------------------------------------------------------

    def status(self) -> dict:
        clients = []
        for rt in self.runtimes.values():
            slot = rt.client.slot
            s = rt.client.session
            clients.append(
                {
                    "client": rt.client.id,
                    "team": slot.team,
                    "side": slot.side,
                    "unum": slot.unum,
                    "version": slot.version,
                    "goalie": slot.goalie,
                    "state": s.state.value,
                    "sequence": None if rt.feed is None else rt.feed.id,
                    "step": None if rt.feed is None else rt.feed.step,
                    "silent_cycles": s.silent_cycles,
                    "view": f"{s.view_width} {s.view_quality}",
                    "synch_see": s.synch_see,
                }
            )
        return {
            "ok": True,
            "port": self.port,
            "clock": self.config.clock,
            "cycle": self.cycle,
            "time": self.wire_time,
            "paused": self.paused,
            "presented": self.presented,
            "timing_ms": _timing_summary(self.lateness),
            "cases": self.caselog.records,
            "clients": clients,
            "feeds": [f.summary() for f in self.queue.feeds],
        }

    async def wait(self, sequence: str | None = None, timeout: float | None = None) -> dict:
        """Until the sequence (every feed with that id), or every feed, is done or incomplete."""

        def pending():
            feeds = self.queue.by_id(sequence) if sequence else self.queue.feeds
            return [f for f in feeds if f.state in ("queued", "running")]

        if sequence is not None and not self.queue.by_id(sequence):
            return {"ok": False, "error": f"no sequence {sequence!r} was fed"}
        with trio.move_on_after(math.inf if timeout is None else timeout) as scope:
            while pending():
                await self._changed.wait()
        feeds = self.queue.by_id(sequence) if sequence else self.queue.feeds
        return {
            "ok": not scope.cancelled_caught,
            "timed_out": scope.cancelled_caught,
            "feeds": [f.summary() for f in feeds],
            **({"error": "timed out"} if scope.cancelled_caught else {}),
        }


async def _sleep_until_precisely(deadline: float, spin: float) -> None:
    """``trio.sleep_until`` that is not a millisecond late: sleep to ``spin`` seconds before
    the deadline, then yield to the other tasks until it is reached. (``spin=0`` for virtual
    clocks, where time only moves while every task sleeps.)"""
    if spin <= 0:
        await trio.sleep_until(deadline)
        return
    if deadline - trio.current_time() > spin:
        await trio.sleep_until(deadline - spin)
    # yield to the other tasks until just before the boundary, then wait it out without
    # yielding: a task run at the boundary (a datagram to handle, a control request) would
    # make the cycle that much late
    while trio.current_time() < deadline - HARD_SPIN:
        await trio.lowlevel.checkpoint()
    while trio.current_time() < deadline:
        pass


def _timing_summary(samples) -> dict | None:
    """Median and p99 of how late the last cycles started and when their sends were done."""
    if not samples:
        return None
    late = sorted(x for x, _ in samples)
    done = sorted(y for _, y in samples)

    def q(xs, f):
        return round(xs[min(len(xs) - 1, int(f * (len(xs) - 1)))], 3)

    return {
        "cycles": len(late),
        "start_late_median": q(late, 0.5),
        "start_late_p99": q(late, 0.99),
        "sent_median": q(done, 0.5),
        "sent_p99": q(done, 0.99),
    }


def _command_record(data: bytes, compressed: bool, dg) -> dict:
    """A datagram of the cycle as the case log shows it: raw text, parsed commands."""
    raw = "<zlib>" if compressed else data.split(b"\0", 1)[0].decode("latin-1")
    parsed = [] if dg is None else [format_command(c) for c in dg.commands]
    return {"raw": raw, "parsed": parsed, "error": bool(dg and dg.syntax_error)}


def action_record(cmd) -> dict:
    """The body action of a cycle as logged: name and arguments (``none`` without one)."""
    if cmd is None:
        return {"name": "none", "args": []}
    text = format_command(cmd)[1:-1]
    name, _, rest = text.partition(" ")
    if name == "long_kick":
        name = "kick"
    args = []
    for tok in rest.replace("(", " ").replace(")", " ").split():
        try:
            args.append(float(tok))
        except ValueError:
            args.append(tok)
    return {"name": name, "args": args}
