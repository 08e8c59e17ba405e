"""The server's logic without sockets or clocks: datagrams in, datagrams out.

The trio daemon (:mod:`fakeserver.daemon.daemon`) is a thin shell around :class:`ServerCore`:
it hands every datagram it receives, with the sender's address and the port it came to, to
the core and applies what the core returns; at each cycle boundary it asks the core for the
cycle (:meth:`ServerCore.begin_cycle`) and sends it. Every call returns everything it
produced, as h11's ``next_event`` and ``send`` do: nothing is left to be read back from
attributes afterwards. Tests drive the same core with plain calls.

What the core decides (``PROTOCOL_NOTES.md`` sections 1-5):

* a datagram to the init port from an unknown address is an init, a reconnect, a monitor
  init or garbage: the codec parses it, the :class:`Roster` places it, and the reply goes out
  from the client's new dedicated port (errors from the init port);
* a datagram to the init port from a known client: version 8+ gets
  ``(error only_init_allowed_on_init_port)`` from its dedicated port and nothing runs; below 8
  it runs as if sent to the dedicated port (and is logged as the client's like any other);
* a datagram to a dedicated port from anyone but its client is dropped (the real server's
  socket is connected);
* a client's commands run through its :class:`PlayerSession`;
* each cycle: the last cycle's cases are closed, each client's sequence advances, and the
  cycle's messages are made (:mod:`fakeserver.core.presentation`).
"""

from __future__ import annotations

import random

import attrs

from sequences.cases.caselog import end_record_line

from ..bridge.actions import first_body_command
from ..protocol import (
    ChangePlayerType,
    Init,
    InitReply,
    MonitorInit,
    Ok,
    PlayerType,
    Reconnect,
    ReconnectReply,
    RemoteProtocolError,
    Say,
    ServerConnection,
    Think,
    format_server_message,
    frame,
)
from ..protocol import parse_init_port as _parse_init_port
from ..protocol.events import Error
from ..protocol.numbers import c_int
from . import admission, audio, sequencing
from .audio import Hearing
from .caselines import CaseLines
from .client import Client, Pace
from .feeding import Feed, FeedQueue, FeedState, feed_counts
from .monitor import FollowedWorld, MonitorClient, monitor_params, monitor_show
from .options import RcssOptions, parse_rcss_options
from .player_types import default_player_types
from .presentation import Presenter
from .results import (
    Address,
    Closed,
    CoreView,
    Cycle,
    Due,
    DueKind,
    GameSetup,
    Opened,
    PendingCase,
    Received,
    RecordKind,
    Send,
    SequenceEnded,
    SequenceStarted,
    Silent,
    case_record,
)
from .roster import Roster, Slot
from .session import CycleContext, Handled, PlayerSession

__all__ = [
    "Address",
    "Send",
    "Opened",
    "Closed",
    "Received",
    "SequenceStarted",
    "SequenceEnded",
    "Silent",
    "PendingCase",
    "GameSetup",
    "Cycle",
    "Client",
    "ServerCore",
    "default_player_types",
]

ERR_ONLY_INIT = Error("only_init_allowed_on_init_port")


# -- the core -------------------------------------------------------------------------------


@attrs.define
class ServerCore:
    options: RcssOptions = attrs.Factory(lambda: parse_rcss_options([]))
    roster: Roster = attrs.Factory(Roster)
    #: every client there was, by id (gone ones stay for status)
    clients: dict[int, Client] = attrs.Factory(dict)
    monitors: dict[int, MonitorClient] = attrs.Factory(dict)
    queue: FeedQueue = attrs.Factory(FeedQueue)
    player_types: list[PlayerType] = attrs.Factory(list)
    #: (side, unum) for the first inits, in order (``--place l:7``); then rcssserver's order
    place: tuple[tuple[str, int], ...] = attrs.field(default=(), converter=tuple)
    #: place inits at the side and unum of the observed player of the next queued sequence
    as_observed: bool = False
    #: report a client after this many cycles in a row without a body command
    silence_report: int = 50
    #: relay each player's say to the others by rcssserver's hearing rules (:mod:`.audio`)
    relay_say: bool = False
    seed: int = 0
    #: whole cycles a new client is shown idle before its first sequence (synch: 1)
    settle_cycles: int = 0
    #: whole cycles at time 0 in before_kick_off a client is shown before a first sequence
    #: that opens mid-game, as rcssserver shows them before its kick-off
    #: (:func:`~.sequencing.settle_for`; the daemon's ``--lead-in``)
    lead_in_cycles: int = 0
    #: each client's cycles its own (:meth:`begin_client_cycle`: synch mode, every client in
    #: a game of its own), not one cycle for every client (:meth:`begin_cycle`)
    independent: bool = False
    play_mode: str = "before_kick_off"
    cycle: int = 0  # cycles run
    started: bool = False  # a sequence has started (before that, synch mode idles)
    presented: int = 0
    presenter: Presenter = attrs.Factory(Presenter)
    followed: FollowedWorld = attrs.Factory(FollowedWorld)  # whose world monitors are shown
    _live: list[Client] = attrs.Factory(list)  # clients not gone, in connection order
    _lines: CaseLines = attrs.Factory(CaseLines)  # the case log's lines of records
    _next_id: int = 1
    _begun: bool = False  # a cycle has been made
    _rng: random.Random | None = attrs.field(init=False, default=None)  # seeded: relay, placing

    def __attrs_post_init__(self) -> None:
        if self.as_observed:  # each feed to a client at its observed player's place
            assert not self.queue.feeds, "the queue is made by_place before anything is fed"
            self.queue.by_place = True
        if not self.player_types:
            self.player_types = default_player_types(self.options.player["player_types"])
        self._rng = random.Random(self.seed)

    # -- lookup ---------------------------------------------------------------------------

    @property
    def live(self) -> list[Client]:
        """The clients not gone, in connection order."""
        return self._live

    @property
    def wire_time(self) -> int:
        """The latest time on the wire (each client has its own, :attr:`Client.wire_time`:
        it never goes back and stands still where rcssserver's would)."""
        return max((c.showing.wire_time for c in self.clients.values()), default=0)

    def client_at(self, addr: Address) -> Client | None:
        for c in self._live:
            if c.addr == addr:
                return c
        return None

    def context(self, client: Client) -> CycleContext:
        """What the client's session needs to know of this cycle (made once a cycle: the
        time, the client's play mode and ball decide it, the options are fixed)."""
        key = (client.showing.wire_time, client.showing.play_mode, client.showing.ball_dist, client.showing.kick_runs)
        made, ctx = client.pace.context
        if made == key:
            return ctx
        sp = self.options.server
        ctx = CycleContext(
            time=client.showing.wire_time,
            play_mode=client.showing.play_mode,
            ball_kickable=(
                client.showing.kick_runs
                if client.showing.kick_runs is not None
                else client.showing.ball_dist is not None and client.showing.ball_dist <= self.kickable_area
            ),
            say_msg_size=sp["say_msg_size"],
            goalie_max_moves=sp["goalie_max_moves"],
            player_size=sp["player_size"],
            kick_off_offside=sp["forbid_kick_off_offside"],
        )
        client.pace.context = (key, ctx)
        return ctx

    @property
    def kickable_area(self) -> float:
        """player_size + kickable_margin + ball_size (the default player type's)."""
        sp = self.options.server
        return sp["player_size"] + sp["kickable_margin"] + sp["ball_size"]

    def first_phase_ms(self, client_id: int, step_ms: float) -> float | None:
        """Where the client's first problem falls after its init reply in the recording (ms),
        for a sequence with recorded timing that says: the phase of the recorded cycles
        against the agent's own timer, which starts when it gets its init reply. Later than
        one cycle, the phase within a cycle (``step_ms``) of it."""
        c = self.clients.get(client_id)
        if c is None:
            return None
        feed = self.queue.take_for(c.slot.team, c.slot.unum, c.slot.side)
        if feed is None or feed.sequence.header.timing != "recorded" or not feed.problems:
            return None
        since = feed.facts(0).since_init_ms
        if since is None:
            return None
        return since if since < step_ms else since % step_ms

    @property
    def in_play_on(self) -> bool:
        """The fake server's play mode for rcssserver's reconnect rule: play_on while any
        client is shown a problem in play_on (each client has its own play mode; a reconnect
        must not take a playing client's slot over)."""
        return any(c.progress.presenting is not None and c.showing.play_mode == "play_on" for c in self._live)

    def case_record(self, p: PendingCase):
        """The case log's record of a closed cycle (a :class:`~sequences.cases.caselog.CaseRecord`,
        its problem decoded where the feed holds it so): for tools and tests; the daemon
        writes :meth:`record_lines`."""
        return case_record(p, self.queue.get(p.feed))

    def record_lines(self, records) -> list[tuple[str, str]]:
        """The case log's lines of ``records`` (the :class:`PendingCase` and
        :class:`~sequences.cases.caselog.SequenceEndRecord` values the core returned), in order,
        each as (kind, line). A feed whose end line is made keeps its summary only (its
        problems and what was made of them go)."""
        out = []
        for r in records:
            if type(r) is PendingCase:
                out.append((RecordKind.CASE, self._lines.case(r, self.queue.get(r.feed))))
            else:
                out.append((RecordKind.SEQUENCE_END, end_record_line(r)))
                self.queue.retire(r.feed)
        return out

    def shutdown_records(self, reason: str = "shutdown") -> list:
        """The server stops: every running sequence ends incomplete; their end records."""
        return [
            sequencing.end_sequence(c, False, c.pace.cycle, reason)[0]
            for c in self._live
            if c.progress.feed is not None and c.progress.feed.state is FeedState.RUNNING
        ]

    def all_done(self) -> bool:
        """Synch mode: every live client sent this cycle's ``(think)`` sent ``(done)`` (one
        that connected after the thinks went out is not waited for)."""
        return all(c.session.done for c in self._live if c.pace.think_cycle == c.pace.cycle)

    # -- what the shell may know (values, never the core's own objects) --------------------

    def view(self) -> CoreView:
        """The core at this moment, as the clocks and the status read it."""
        return CoreView(
            cycle=self.cycle,
            wire_time=self.wire_time,
            started=self.started,
            independent=self.independent,
            live=tuple(c.id for c in self._live),
            presented=self.presented,
        )

    def status(self, feeds: str = "all") -> dict:
        """The core's part of ``status`` (``docs/control.md``): cycle, time, problems
        presented, every client there was, the observed places with feeds queued, and the
        feeds (``all``: a summary each; ``counts``: :func:`~.feeding.feed_counts`)."""
        queued = self.queue.feeds
        return {
            "cycle": self.cycle,
            "time": self.wire_time,
            "presented": self.presented,
            "clients": [attrs.asdict(c.status()) for c in self.clients.values()],
            "places": [
                {"place": f"{d.place[0]}:{d.place[1]}", "queued": d.feeds, "goalie": d.goalie}
                for d in self.demand()
            ],
            **(
                {"feeds": [f.summary() for f in queued]}
                if feeds == "all"
                else {"feed_counts": feed_counts(queued)}
            ),
        }

    def follow(self, target: tuple[str, int] | None) -> bool:
        """Monitors are shown the world of the expert at ``target`` (team, unum; None: the
        first connected); whether one is connected there now."""
        self.followed.follow(target)
        return self.followed.followed(self._live) is not None

    def monitor_params(self) -> tuple[str, str, tuple[str, ...]]:
        """What a monitor, and a game log after its header, is given: the server's
        parameters, the player parameters and the player types."""
        return monitor_params(self.options, self.player_types)

    def live_versions(self) -> set[int]:
        """The protocol versions of the connected clients."""
        return {c.slot.version for c in self._live}

    # -- feeds ------------------------------------------------------------------------------

    def new_feed(self, sequence, source: str, to=None, hold: int = 1) -> Feed:
        """A feed of ``sequence`` with the next number, not queued yet: the shell prepares
        it off the loop (:func:`~.feeding.prepare_feeds`) and then :meth:`enqueue` s it."""
        return self.queue.new(sequence, source, to, hold)

    def enqueue(self, feeds) -> list[dict]:
        """Queue feeds made by :meth:`new_feed`; their summaries."""
        return [self.queue.enqueue(f).summary() for f in feeds]

    def held_prepared(self) -> int:
        """Problems of the feeds not finished that are held decoded (not as lines)."""
        return sum(f.size for f in self.queue.feeds if not f.state.finished and not f.compact)

    def feeds_pending(self, sequence: str | None = None) -> bool:
        """Some feed of ``sequence`` (of any, for None) is queued or running."""
        if sequence is None:
            return not self.queue.all_finished()
        return any(not f.state.finished for f in self.queue.by_id(sequence))

    def feed_summaries(self, sequence: str | None = None) -> list[dict]:
        """A summary of each feed of ``sequence`` (of every feed, for None), in order fed;
        none where no such sequence was fed."""
        return [f.summary() for f in (self.queue.by_id(sequence) if sequence else self.queue.feeds)]

    # -- placement (the operator's choice of side and unum) --------------------------------

    def expect(self, places) -> tuple[tuple[str, int], ...]:
        """The next inits are placed at ``places`` ((side, unum), in order; as observed,
        with that place's observed game): what an engine that starts its experts one at a
        time says before each, so that no feed starting meanwhile moves the place its
        command line names. Returns the places still expected."""
        for side, unum in places:
            if side not in ("l", "r") or not 1 <= unum <= 11:
                raise ValueError(f"a place is a side l or r and a unum 1..11, got {side}:{unum}")
        self.place = (*self.place, *places)
        return self.place

    def demand(self) -> list:
        """As observed: the places with feeds queued for them
        (:class:`~.feeding.PlaceDemand`, in the order first fed), else none."""
        return self.queue.demand() if self.as_observed else []

    def versions_for(self, feed: Feed) -> set[int]:
        """The protocol versions a feed's see texts are likely needed in: its addressee's,
        else every connected client's, and the observed player's."""
        live = [c.slot for c in self._live]
        if feed.to is not None:
            live = [s for s in live if (s.team, s.unum) == feed.to] or live
        versions = {s.version for s in live}
        if feed.sequence.header.version is not None:
            versions.add(feed.sequence.header.version)
        return versions

    # -- the init port --------------------------------------------------------------------

    def receive_init_port(self, addr: Address, data: bytes) -> Received:
        known = self.client_at(addr)
        if known is not None:
            if known.slot.version >= 8:
                return Received((Send(known.id, known.addr, known.conn.send(ERR_ONLY_INIT)),))
            return self.receive_dedicated(known.id, addr, data)
        try:
            req = _parse_init_port(data)
        except RemoteProtocolError as exc:
            return Received(tuple(Send(None, addr, _plain(r)) for r in exc.replies))
        if req is None:
            return Received()
        if isinstance(req, MonitorInit):
            return self._monitor_init(addr, req)
        try:
            if isinstance(req, Init):
                (want_side, want_unum, game), self.place = admission.placement(
                    self.place, self.as_observed, self._live, self.queue
                )
                # a placed unum is free of live clients, or as observed shared by several
                # (each in a game of its own); one that left may be taken over
                slot = self.roster.init(req, want_side, want_unum, takeover=want_unum is not None)
                reply = InitReply(slot.side, slot.unum, self.play_mode)
                notes: list = []
                outputs = self._connect(addr, slot, reply, True, game, notes)
                return Received(tuple(outputs), notes=tuple(notes))
            assert isinstance(req, Reconnect)
            slot = self.roster.reconnect(req, self.in_play_on)
        except RemoteProtocolError as exc:
            return Received(tuple(Send(None, addr, _plain(r)) for r in exc.replies))
        records: list = []
        notes: list = []
        outputs: list = []
        for c in list(self._live):
            if c.slot.team == slot.team and c.slot.unum == slot.unum:
                slot = c.slot  # the new address takes the slot over
                closed = self.close_client(c.id, "replaced by a reconnect")
                outputs += closed.outputs
                records += closed.records
                notes += closed.notes
        outputs += self._connect(addr, slot, ReconnectReply(slot.side, self.play_mode), False)
        return Received(tuple(outputs), records=tuple(records), notes=tuple(notes))

    def _connect(
        self, addr: Address, slot: Slot, reply, is_init: bool, game=None, notes=None
    ) -> list:
        cid = self._next_id
        self._next_id += 1
        conn = ServerConnection(slot.version)
        joined = self.cycle if self._begun else -1  # the cycle shown as it connected
        held = {c.seat for c in self._live if (c.slot.team, c.slot.side, c.slot.unum) == (slot.team, slot.side, slot.unum)}
        seat = next(k for k in range(1, len(held) + 2) if k not in held)
        most = self.options.server["hear_max"]
        client = Client(
            cid, addr, slot, conn, PlayerSession(slot), seat=seat,
            hearing=Hearing(most, most),  # Player(): full capacity at connection
            pace=Pace(joined=joined, cycle=joined),
        )  # fmt: skip
        self.clients[cid] = client
        self._live.append(client)
        out: list = [Opened(cid, addr, slot), Send(cid, addr, conn.send(reply))]
        out += [
            Send(cid, addr, d)
            for d in admission.init_messages(conn, slot.version, self.options, self.player_types, game)
        ]
        if is_init and slot.version >= 18:
            out.append(Send(cid, addr, conn.send(Ok("synch_see"))))
        if game and slot.version >= 7:
            # the substitutions the observed player was told of (teammates with their type)
            for unum, type_id in game.get("change_player_types", ()):
                out.append(Send(cid, addr, conn.send(ChangePlayerType(unum, type_id))))
        self.presenter.idle_tail(client)  # made now rather than in a busy first cycle
        if game and notes is not None:
            notes.append(admission.game_setup(cid, game, self.options))
        return out


    # -- a dedicated port -----------------------------------------------------------------

    def receive_dedicated(self, client_id: int, addr: Address, data: bytes, now=None) -> Received:
        client = self.clients.get(client_id)
        if client is None or addr != client.addr or client.session.gone:
            return Received()  # a stranger, or a closed port: the real kernel drops it
        compressed = client.conn.compression > 0
        dg = client.conn.receive_datagram(data)
        handled: Handled = client.session.handle(dg, self.context(client))
        # kept as received; formatted for the case log when its record is made
        first_answer = sequencing.take_datagram(client, data, compressed, dg, first_body_command(dg), now)
        out: list = [Send(client.id, client.addr, client.conn.send(e)) for e in handled.now]
        if handled.after_sense_body:
            self.presenter.after_sense_body(client, handled.after_sense_body)
        if handled.sense_body_requested:
            text = self.presenter.sense_body(client, client.showing.wire_time)
            out.append(Send(client.id, client.addr, text))
        if self.relay_say:
            for cmd in dg.commands:
                if type(cmd) is Say and len(cmd.message) <= self.options.server["say_msg_size"]:
                    out += audio.relay(self._live, client, cmd.message, self.options.server, self._rng)
        records: tuple = ()
        notes: tuple = ()
        if client.session.gone:
            closed = self.close_client(client.id, "bye")
            out += closed.outputs
            records, notes = closed.records, closed.notes
        return Received(
            tuple(out), client.id, dg, handled, records, notes, first_answer, client.session.done
        )

    # -- monitors (fakeserver.core.monitor) -----------------------------------------------

    def _monitor_init(self, addr: Address, req: MonitorInit) -> Received:
        version = c_int(req.version)  # rcssserver's (int): NaN, inf and 1e309 fail below
        if not 3 <= version <= 5:  # binary (1, 2) and JSON (-1) monitors
            return Received((Send(None, addr, _plain(Error("illegal_client_version"))),))
        mid = self._next_id
        self._next_id += 1
        self.monitors[mid] = MonitorClient(mid, addr, version)
        server, player, types = monitor_params(self.options, self.player_types)
        texts = (server, player, *types)
        return Received((Opened(mid, addr, None, version), *(Send(mid, addr, frame(t)) for t in texts)))


    def receive_monitor(self, mid: int, addr: Address, data: bytes) -> Received:
        """A monitor's datagram: ``(dispbye)`` ends it; its other commands (kick-off, drop
        ball, moving players) would change a shared world the fake server does not have,
        and are ignored."""
        mon = self.monitors.get(mid)
        if mon is None or addr != mon.addr:
            return Received()
        if data.split(b"\0", 1)[0].strip().startswith(b"(dispbye"):
            del self.monitors[mid]
            return Received((Closed(mid, "bye"),))
        return Received()

    def close_client(self, client_id: int, reason: str) -> Received:
        """The client is gone (bye, vanished, a failed send, replaced): its session ends and
        its running sequence is incomplete. Returns the outputs ([Closed] once, none after),
        the sequence's end record and notes."""
        if client_id in self.monitors:
            del self.monitors[client_id]
            return Received((Closed(client_id, reason),), client_id)
        client = self.clients.get(client_id)
        if client is None or client not in self._live:
            return Received(client=client_id)
        if not client.session.gone:
            client.session.transition("gone")
        ended = sequencing.leave(client, client.pace.cycle, reason)
        self._live.remove(client)
        return Received((Closed(client.id, reason),), client.id, records=ended[:1], notes=ended[1:])

    def waiting_for_done(self) -> list[int]:
        """Synch mode: the live clients that have not sent ``(done)`` this cycle."""
        return [c.id for c in self._live if not c.session.done and c.pace.think_cycle == c.pace.cycle]

    # -- cycles ---------------------------------------------------------------------------

    def begin_cycle(self, k: int, wall: float = 0.0) -> Cycle:
        """Close the last cycle and make this one (``k``: cycles since the start; ``wall``:
        the Unix time now, for the records)."""
        head = self.begin_cycle_heads(k, wall)
        rest = self.cycle_rest(k)
        return attrs.evolve(rest, sends=head.sends + rest.sends, records=head.records, notes=head.notes)

    def begin_cycle_heads(self, k: int, wall: float = 0.0) -> Cycle:
        """:meth:`begin_cycle` in two halves, so that a shell can send every client's
        sense_body before the rest of the cycle is made: this half closes the last cycle,
        takes the next problems and makes the heads (a new play mode's referee hear, hears
        due before the sense_body, the sense_body); :meth:`cycle_rest`, called next, makes
        the rest (``sends``, ``later``, ``length_ms``)."""
        self.cycle = k
        self._begun = True
        records: list = []
        notes: list = []
        for c in self._live:
            c.pace.cycle = k
            closed = self._close_cycle(c, wall)
            records += closed.records
            notes += closed.notes
        for c in self._live:
            started = self._advance(c)
            if started is not None:
                notes.append(started)
            self.presenter.advance_time(c)
        if self.relay_say:
            for c, hears in audio.hearing_cycle(self._live, self.options.server, self._rng):
                self.presenter.after_sense_body(c, hears)
        sends: list[Send] = []
        # every client's sense_body first, then the rest of the cycle's messages: the time a
        # sense_body leaves does not depend on how much the clients before it were sent
        for c in self._live:
            sends += [Send(c.id, c.addr, d) for d in self.presenter.head(c, c.showing.wire_time)]
        return Cycle(tuple(sends), (), tuple(records), tuple(notes))

    def cycle_rest(self, k: int, now=None) -> Cycle:
        """The second half of :meth:`begin_cycle`: what follows the heads (the sees of
        synch-see players, hears, replies due after the sense_body, monitors' shows), what is
        due later in the cycle, and its length (``now``: the shell's clock, as it sends them)."""
        sends: list[Send] = []
        later: list[Due] = []
        for c in self._live:
            sends += [Send(c.id, c.addr, d) for d in self.presenter.rest(c, k, c.showing.wire_time, now)]
            later += [Due(offset, c.id, kind, i) for offset, kind, i in self.presenter.later(c, k)]
        later.sort(key=lambda due: due.offset_ms)
        sends += self._monitor_shows()
        lengths = [self.presenter.cycle_ms(c) for c in self._live]
        length = max((x for x in lengths if x is not None), default=None)
        return Cycle(tuple(sends), tuple(later), (), (), length)

    def begin_client_cycle(self, client_id: int, wall: float = 0.0, now=None) -> Cycle:
        """Synch mode with every client in a game of its own (``independent``): close the
        client's last cycle and make its next one whole, in the order rcssserver sends a
        synch cycle (the referee's hears and the sense_body, the rest, the classic sees due
        in it), then its ``(think)``; the client's cycles run as fast as it answers, never
        waiting for another's ``(done)``. ``wall``: the Unix time, for the records; ``now``:
        the shell's clock. The cycle is ``idle`` where the client was shown nothing and
        nothing is queued that it may take (rcssserver's before-kick-off pace is the
        shell's to keep)."""
        c = self.clients.get(client_id)
        if c is None or c not in self._live:
            return Cycle()
        self.cycle += 1
        self._begun = True
        c.pace.cycle += 1
        closed = self._close_cycle(c, wall)
        started = self._advance(c)
        notes = closed.notes if started is None else (*closed.notes, started)
        self.presenter.advance_time(c)
        p, t = self.presenter, c.showing.wire_time
        data = [*p.head(c, t), *p.rest(c, c.pace.cycle, t, now)]
        for _offset, kind, i in p.later(c, c.pace.cycle):
            message = p.later_message(c, kind, i, t, now)
            if message is not None:
                data.append(message)
        sends = [Send(c.id, c.addr, d) for d in data]
        if self.monitors and self.followed.followed(self._live) is c:
            sends += self._monitor_shows()
        sends.append(self.think(c.id))
        idle = c.progress.feed is None and self.queue.take_for(c.slot.team, c.slot.unum, c.slot.side) is None
        return Cycle(tuple(sends), (), closed.records, notes, None, idle)

    def _monitor_shows(self) -> list[Send]:
        """Every monitor's show of this cycle: the followed expert's world, or the plain show."""
        sends = []
        for mon in self.monitors.values():
            shown = self.followed.show(mon.version, self.cycle, self._live, self.roster, self.presented_problem)
            show = shown or monitor_show(mon, self.roster, self._live, self.options, self.presented_problem)
            sends.append(Send(mon.id, mon.addr, show))
        return sends

    def presented_problem(self, client_id: int, facts: bool = False):
        """The problem the client is shown this cycle (None between sequences, or while a
        problem is held for several cycles); ``facts``: what it says
        (:class:`~.compiled.Facts`), without decoding it."""
        c = self.clients.get(client_id)
        if c is None or c.progress.presenting is None or c.progress.presenting[0].hold != 1:
            return None
        feed, step = c.progress.presenting
        return feed.facts(step) if facts else feed.problems[step]

    def later_message(
        self, client_id: int, kind: DueKind = DueKind.SEE, index: int = 0, now: float | None = None
    ) -> Send | None:
        """A message due later in the cycle (:attr:`Cycle.later`), made ``now`` (shell's clock)."""
        c = self.clients.get(client_id)
        if c is None or c.session.gone:
            return None
        data = self.presenter.later_message(c, kind, index, c.showing.wire_time, now)
        return None if data is None else Send(c.id, c.addr, data)

    def think(self, client_id: int) -> Send | None:
        """``(think)`` for the client (made again only when its compression changes)."""
        c = self.clients.get(client_id)
        if c is None or c.session.gone:
            return None
        pace = c.pace
        pace.think_cycle = pace.cycle
        level, data = pace.think_made
        if level != c.conn.compression:
            level = c.conn.compression
            data = c.conn.send(Think())
            pace.think_made = (level, data)
        return Send(c.id, c.addr, data)

    def _close_cycle(self, c: Client, wall: float) -> sequencing.CycleClosed:
        closed = sequencing.close_cycle(c, wall, c.pace.cycle, self.silence_report)
        self.presented += closed.presented
        return closed

    def _advance(self, c: Client) -> SequenceStarted | None:
        lead_in = self.lead_in_cycles  # :func:`~.sequencing.settle_for`
        started = sequencing.advance(c, self.queue, c.pace.cycle, self.settle_cycles, lead_in)
        if started is not None:
            self.started = True
        return started


def _plain(event) -> bytes:
    """An error from the init port: version-independent, never compressed."""
    return frame(format_server_message(event, 19))

