"""A connected client as the core keeps it: its slot, codec connection and session, what
it is shown (feed, step, play mode, time) and what it answered in the cycle (:class:`Answers`);
and the values the core hands out of it (:class:`Listener` for the hearing rules,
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

__all__ = ["Client", "Answers", "Listener", "ClientStatus"]

Address = tuple[str, int]

#: a held problem: the least time after its see went out for a command to be an answer to it
#: (the agent reads and parses the see first; a Python stub or Krislet's Java take some ms)
REACTION_S = 0.020


@attrs.define
class Answers:
    """What the agent sent while a problem was shown: every datagram, its first body
    command, and (a problem held for several cycles) the cycles held and the first body
    command run over them. A held problem's answer is the first body command after a see
    showed it (``seen``): one sent before answers what was shown before; only where no see
    went out while it was held does the first one over its cycles (``early``) stand."""

    #: (bytes, came compressed, parsed) of every datagram
    commands: list = attrs.Factory(list)
    first_body: object | None = None  # the first body command the agent sent
    held: int = 0  # cycles the problem shown has been held for already
    held_executed: object | None = None  # the first body command run while it was held
    seen: bool = False  # a see has shown the problem (the agent has had it)
    #: when the first see showing it went out (the shell's clock, s; None: not told)
    seen_at: float | None = None
    early: object | None = None  # a held problem: the first body command before its see

    def saw(self, now: float | None) -> None:
        """A see showed the problem (at ``now``, where the shell says): the first one counts."""
        if not self.seen:
            self.seen, self.seen_at = True, now

    def offer(self, body, held: bool, now: float | None = None) -> bool:
        """A datagram's first body command (or None) while there is no answer yet, come at
        ``now`` (the shell's clock, where it says): whether it is the answer. For a held
        problem, only once a see has shown it, and not sooner than :data:`REACTION_S` after
        it went out: one that comes at once was made from the see before (the agent's timer
        fired while the new see waited in its socket or was being parsed)."""
        if body is None:
            return False
        if not held or (
            self.seen and (now is None or self.seen_at is None or now - self.seen_at >= REACTION_S)
        ):
            self.first_body = body
            return True
        if self.early is None:
            self.early = body  # held, its see not out yet: an answer to what came before
        return False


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
    #: replies to send right after the next sense_body (v8+ own hear)
    after_sense_body: list = attrs.Factory(list)
    #: the play mode this client is in (each client is shown its own problems)
    play_mode: str = "before_kick_off"
    #: the distance of the ball in the problem shown this cycle (None: not seen)
    ball_dist: float | None = None
    #: whether a kick runs this cycle, where the recording says (None: by ``ball_dist``)
    kick_runs: bool | None = None
    #: the play mode the agent last heard from the referee
    heard_mode: str = "before_kick_off"
    view_clock: ViewClock = attrs.Factory(ViewClock)
    feed: Feed | None = None
    presenting: tuple[Feed, int] | None = None  # (feed, step) shown this cycle
    #: what the agent sent in the cycle (or the cycles a held problem is shown)
    answers: Answers = attrs.Factory(lambda: Answers())
    last_see_tail: str | None = None
    reported_silence: bool = False
    think: tuple = (-1, b"")  # (compression level, the (think) datagram)
    thought: int = -1  # the cycle it was last sent (think) in (synch mode)
    #: the time this client is shown (each client's clock stands still on its own)
    wire_time: int = 0
    hearing: Hearing = attrs.Factory(Hearing)  # ``--relay-say``
    #: the core's cycle shown when it connected (-1: before the first)
    joined: int = -1
    #: the cycle it is shown: the core's (every client in one cycle), or its own count
    #: (synch mode, each in a game of its own), from ``joined`` on
    cycle: int = -1
    #: its seat at its place: 1, or the lowest not held by a live client there (as observed,
    #: several clients stand at one place, each in a game of its own)
    seat: int = 1
    #: this cycle ends its lead-in: the kick-off taken, play_on at time 1 (idle)
    kick_off: bool = False
    #: the feeds that ended since its last body command (numbers; the last 256)
    silent_ends: collections.deque = attrs.Factory(lambda: collections.deque(maxlen=256))
    #: the ``presenting`` the presenter last looked up, and its problem's facts
    shown: tuple = (None, None)
    #: the last context made for this client, and what it was made of
    _context: tuple = (None, None)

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
            silent_feeds=tuple(self.silent_ends),
        )
