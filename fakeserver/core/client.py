"""A connected client as the core keeps it: who it is (its slot, codec connection, session,
seat, hearing), and its state in three parts, each written by one module only:

* :class:`Showing`, what it is shown (play mode, time, the last see, the hears due after its
  sense_body): written by :mod:`.presentation`;
* :class:`Progress`, its way through its sequences (the feed, the problem presented, what it
  answered: :class:`Answers`, its silences): written by :mod:`.sequencing`;
* :class:`Pace`, its cycles (the cycle shown, its ``(think)``, the context made for the
  session): written by :mod:`.servercore`.

:class:`Client` reads them through properties without setters, so a write that bypasses
the owner raises; ``tests/test_layers.py`` checks the writers over the source. And the
values the core hands out of a client (:class:`Listener` for the hearing rules,
:class:`ClientStatus` for ``status``)."""

from __future__ import annotations

import collections

import attrs

from sequences.cases.caselog import ClientRef

from ..protocol import ServerConnection
from ..protocol.timing import ViewClock
from .audio import Hearing
from .feeding import Feed
from .roster import Slot
from .session import PlayerSession

__all__ = ["Client", "Showing", "Progress", "Pace", "Answers", "Listener", "ClientStatus", "OWNERS"]

Address = tuple[str, int]

#: a held problem: the least time after its see went out for a command to be an answer to it
#: (the agent reads and parses the see first; a Python stub or Krislet's Java take some ms)
REACTION_S = 0.020


@attrs.define
class Answers:
    """What the agent sent while a problem was shown: every datagram, its first body
    command, and (a problem held for several cycles) the cycles held and the first body
    command run over them. A held problem's answer is the first body command after a see
    showed it (:attr:`Showing.seen_at`): one sent before answers what was shown before; only
    where no see went out while it was held does the first one over its cycles (``early``)
    stand. Part of :class:`Progress`: changed by :mod:`.sequencing` only."""

    #: (bytes, came compressed, parsed) of every datagram
    commands: list = attrs.Factory(list)
    first_body: object | None = None  # the first body command the agent sent
    held: int = 0  # cycles the problem shown has been held for already
    held_executed: object | None = None  # the first body command run while it was held
    early: object | None = None  # a held problem: the first body command before its see

    def offer(self, body, held: bool, now: float | None, seen: bool, seen_at: float | None) -> bool:
        """A datagram's first body command (or None) while there is no answer yet, come at
        ``now`` (the shell's clock, where it says): whether it is the answer. For a held
        problem, only once a see has shown it (``seen``, at ``seen_at``), and not sooner than
        :data:`REACTION_S` after it went out: one that comes at once was made from the see
        before (the agent's timer fired while the new see waited in its socket or was being
        parsed)."""
        if body is None:
            return False
        if not held or (seen and (now is None or seen_at is None or now - seen_at >= REACTION_S)):
            self.first_body = body
            return True
        if self.early is None:
            self.early = body  # held, its see not out yet: an answer to what came before
        return False


@attrs.define
class Showing:
    """What the client is shown: written by :mod:`.presentation` only."""

    #: the play mode this client is in (each client is shown its own problems)
    play_mode: str = "before_kick_off"
    #: the play mode the agent last heard from the referee
    heard_mode: str = "before_kick_off"
    #: the time this client is shown (each client's clock stands still on its own)
    wire_time: int = 0
    #: the distance of the ball in the problem shown this cycle (None: not seen)
    ball_dist: float | None = None
    #: whether a kick runs this cycle, where the recording says (None: by ``ball_dist``)
    kick_runs: bool | None = None
    #: (feed number, see text) of the last see shown with objects in it: a problem without
    #: a see of its own shows the world as last shown, within its sequence
    last_see: tuple = (None, None)
    #: replies to send right after the next sense_body (v8+ own hear, relayed hears)
    after_sense_body: list = attrs.Factory(list)
    #: the ``presenting`` last looked up, and its problem's facts
    lookup: tuple = (None, None)
    #: the ``presenting`` a see last showed, and when its first see went out (the shell's
    #: clock, s; None: not told): a held problem's answer comes after it
    seen_for: object = None
    seen_at: float | None = None
    view_clock: ViewClock = attrs.Factory(ViewClock)
    #: a closed loop running (:mod:`sequences.connecting.closed`): (feed number, the step
    #: last shown, its :class:`~sequences.connecting.closed.Loop`, that step's world)
    loop: tuple = (None, -1, None, None)
    #: the ``presenting`` a loop's view was made for, and it (:class:`~.presentation.LoopShown`)
    loop_shown: tuple = (None, None)


@attrs.define
class Progress:
    """The client's way through its sequences: written by :mod:`.sequencing` only."""

    feed: Feed | None = None
    presenting: tuple[Feed, int] | None = None  # (feed, step) shown this cycle
    #: what the agent sent in the cycle (or the cycles a held problem is shown)
    answers: Answers = attrs.Factory(Answers)
    reported_silence: bool = False
    #: the feeds that ended since its last body command (numbers; the last 256)
    silent_feeds: collections.deque = attrs.Factory(lambda: collections.deque(maxlen=256))
    #: this cycle ends its lead-in: the kick-off taken, play_on at time 1 (idle)
    kick_off: bool = False
    #: what rcssserver's rules ran in the cycle last closed (its body command, with the
    #: turn_neck among the others; None: nothing): a closed loop's next step moves by it
    ran: object | None = None


@attrs.define
class Pace:
    """The client's cycles: written by :mod:`.servercore` only."""

    #: the core's cycle shown when it connected (-1: before the first)
    joined: int = -1
    #: the cycle it is shown: the core's (every client in one cycle), or its own count
    #: (synch mode, each in a game of its own), from ``joined`` on
    cycle: int = -1
    #: (compression level, the ``(think)`` datagram made at it): made again when it changes
    think_made: tuple = (-1, b"")
    #: the cycle it was last sent ``(think)`` in (synch mode)
    think_cycle: int = -1
    #: the last context made for its session, and what it was made of
    context: tuple = (None, None)


#: which module may write each part of a client (``tests/test_layers.py`` checks it)
OWNERS = {"showing": "presentation", "progress": "sequencing", "pace": "servercore"}


@attrs.frozen
class Listener:
    """A listener (or speaker) as rcssserver's hearing rules see it."""

    team: str
    side: str
    unum: int
    version: int
    wire_time: int
    pos: tuple[float, float]
    body_dir: float
    ear_complete: dict
    ear_partial: dict
    focus_target: tuple | None


@attrs.frozen
class ClientStatus:
    client: int
    team: str
    side: str
    unum: int
    version: int
    goalie: bool
    state: str
    sequence: str | None
    step: int | None
    silent_cycles: int
    view: str
    synch_see: bool
    #: the feeds that ended while it has been silent (answered by an agent that may be wedged)
    silent_feeds: tuple[int, ...] = ()


@attrs.define
class Client:
    id: int
    addr: Address
    slot: Slot
    conn: ServerConnection
    session: PlayerSession
    #: its seat at its place: 1, or the lowest not held by a live client there (as observed,
    #: several clients stand at one place, each in a game of its own)
    seat: int = 1
    hearing: Hearing = attrs.Factory(Hearing)  # ``--relay-say`` (:mod:`.audio`)
    showing: Showing = attrs.Factory(Showing)
    progress: Progress = attrs.Factory(Progress)
    pace: Pace = attrs.Factory(Pace)

    # read-only views of the parts (a write goes to the part, by its owner)

    @property
    def play_mode(self) -> str:
        return self.showing.play_mode

    @property
    def wire_time(self) -> int:
        return self.showing.wire_time

    @property
    def ball_dist(self) -> float | None:
        return self.showing.ball_dist

    @property
    def feed(self) -> Feed | None:
        return self.progress.feed

    @property
    def presenting(self) -> tuple[Feed, int] | None:
        return self.progress.presenting

    @property
    def answers(self) -> Answers:
        return self.progress.answers

    @property
    def silent_feeds(self) -> collections.deque:
        return self.progress.silent_feeds

    @property
    def kick_off(self) -> bool:
        return self.progress.kick_off

    @property
    def cycle(self) -> int:
        return self.pace.cycle

    @property
    def seen(self) -> bool:
        """A see has shown the problem presented now (the agent has had it)."""
        return self.showing.seen_for is not None and self.showing.seen_for is self.progress.presenting

    @property
    def ref(self) -> ClientRef:
        s = self.slot
        return ClientRef(s.team, s.unum, s.side, s.version, self.id, self.seat)

    def listener(self) -> Listener:
        """What hearing rules need of this client, as a value (:mod:`.audio`)."""
        s, slot = self.session, self.slot
        return Listener(
            slot.team, slot.side, slot.unum, slot.version, self.wire_time,
            s.pos, s.body_dir, dict(s.ear_complete), dict(s.ear_partial), s.focus_target,
        )  # fmt: skip

    def status(self) -> ClientStatus:
        """The client as ``status`` shows it."""
        slot, s = self.slot, self.session
        return ClientStatus(
            client=self.id,
            team=slot.team,
            side=slot.side,
            unum=slot.unum,
            version=slot.version,
            goalie=slot.goalie,
            state=s.state.value,
            sequence=None if self.feed is None else self.feed.id,
            step=None if self.feed is None else self.feed.step,
            silent_cycles=s.silent_cycles,
            view=f"{s.view_width} {s.view_quality}",
            synch_see=s.synch_see,
            silent_feeds=tuple(self.silent_feeds),
        )
