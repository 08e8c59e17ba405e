"""What the server core returns: every call of :class:`~.servercore.ServerCore` returns
values of these types, as h11's ``next_event`` and ``send`` do, and nothing is left to be
read back from the core's attributes afterwards. The shell applies the outputs in order
(:class:`Send`, :class:`Opened`, :class:`Closed`), writes the records and logs the notes."""

from __future__ import annotations

import enum
from typing import NamedTuple

import attrs

from sequences.cases.caselog import CaseRecord, ClientRef

from ..bridge.actions import action_of, logged_datagram
from ..protocol import PlayerDatagram
from .feeding import Feed
from .roster import Slot
from .session import Handled

__all__ = [
    "Address",
    "Send",
    "Opened",
    "Closed",
    "SequenceStarted",
    "SequenceEnded",
    "Silent",
    "GameSetup",
    "PendingCase",
    "Received",
    "Cycle",
    "Due",
    "DueKind",
    "RecordKind",
    "CoreView",
    "case_record",
]

Address = tuple[str, int]


@attrs.frozen
class Send:
    """Send ``data`` to ``addr``; from the init port when ``client`` is None, else from that
    client's dedicated port."""

    client: int | None
    addr: Address
    data: bytes


@attrs.frozen
class Opened:
    """A client got a (new) dedicated port: the shell binds a socket for it *before* sending
    the Sends that follow."""

    client: int
    addr: Address
    slot: Slot | None  # None: a monitor
    #: a monitor's protocol version (None: a player)
    monitor: int | None = None


@attrs.frozen
class Closed:
    """The client is gone (bye, vanished, replaced by a reconnect): the shell closes its
    dedicated port; later datagrams to it get nothing."""

    client: int
    reason: str


@attrs.frozen
class SequenceStarted:
    """A client started a fed sequence: the feed's number and sequence id, the observed
    team it is of, and its length."""

    client: int
    feed: int
    sequence: str
    team: str
    problems: int
    cycle: int


@attrs.frozen
class SequenceEnded:
    """A client's sequence ended, whole (``complete``) or not: the feed's number and
    sequence id, how many of its problems were presented, and why where it did not end
    whole."""

    client: int
    feed: int
    sequence: str
    complete: bool
    presented: int
    cycle: int
    reason: str | None = None


@attrs.frozen
class Silent:
    """The client sent no body command for ``cycles`` cycles in a row while fed."""

    client: int
    cycles: int
    cycle: int


@attrs.frozen
class GameSetup:
    """A client was given an observed game's setup: how many parameters came from it, which
    of those were supplied with the sequence (not by the trace), and which of the others this
    server's own options set (the rest are rcssserver's defaults)."""

    client: int
    observed: dict  # module -> count of parameters from the game
    supplied: tuple[str, ...]
    assumed_from_options: tuple[str, ...]
    assumed_defaults: int


@attrs.frozen
class PendingCase:
    """A closed cycle's case, with what its record is made of (``feed``: the feed's number;
    its line is made by :meth:`~.servercore.ServerCore.record_lines` once the next cycle's
    datagrams are out)."""

    client: ClientRef
    feed: int
    step: int
    commands: tuple  # (datagram bytes, came compressed, parsed datagram) of the cycle
    body: object | None  # the first body command sent in the cycle
    executed: object | None  # the body command rcssserver's rules ran
    cycle: int  # the wire cycle
    wall: float
    held: int = 1  # cycles the problem was shown (``hold``)
    #: a closed-loop step: the problem as shown and its line (the feed's was the plan)
    shown: tuple | None = None
    #: a closed-loop step or the target after one: how far the loop's observer stood from
    #: the planned (or recorded) one (m)
    observer: float | None = None


@attrs.frozen
class Received:
    """What one received datagram did (or a client's close): the outputs to apply in order;
    whose command it was (``client``, None for an init-port request), the parsed datagram and
    what the session ran (None where no session handled it); the log records and notes it
    produced (a bye ends the client's sequence); whether it was the cycle's first answer and
    whether the client is done with the cycle."""

    outputs: tuple = ()
    client: int | None = None
    datagram: PlayerDatagram | None = None
    handled: Handled | None = None
    records: tuple = ()
    notes: tuple = ()
    #: the datagram carried the client's first body command of the cycle (its answer)
    first_answer: bool = False
    #: after it, the client has sent ``(done)`` this cycle (synch mode)
    done: bool = False


class DueKind(enum.StrEnum):
    """What a message due later in a cycle is."""

    SEE = "see"  # the client's see (its view schedule's, or the problem's own at its offset)
    HEAR = "hear"  # one of the problem's hears recorded after the sense_body


class RecordKind(enum.StrEnum):
    """What a case log line is (:meth:`~.servercore.ServerCore.record_lines`)."""

    CASE = "case"
    SEQUENCE_END = "sequence_end"


class Due(NamedTuple):
    """A message due later in a cycle: when (ms after the cycle's start), to which client,
    what, and which of them (ask :meth:`~.servercore.ServerCore.later_message` for its
    datagram then)."""

    offset_ms: float
    client: int
    kind: DueKind
    index: int


@attrs.frozen
class Cycle:
    """One cycle as the core made it: the datagrams of its start, in order (every client's
    sense_body first, then the rest), what is due later in it (:class:`Due`, in time order),
    and the records and notes of the cycle that closed."""

    sends: tuple[Send, ...] = ()
    later: tuple[Due, ...] = ()
    records: tuple = ()  # PendingCase | SequenceEndRecord, in order
    notes: tuple = ()  # SequenceStarted | SequenceEnded | Silent | Closed
    #: how long this cycle lasts in ms where the problems shown say (recorded timing: as
    #: long as the recorded cycle, the longest of them); None: ``simulator_step``
    length_ms: float | None = None
    #: one client's cycle (:meth:`~.servercore.ServerCore.begin_client_cycle`) that showed
    #: it nothing, with nothing queued that it may take
    idle: bool = False


@attrs.frozen
class CoreView:
    """The core at one moment, as the shell reads it (:meth:`~.servercore.ServerCore.view`):
    cycles run, the latest time on the wire, whether a sequence has started, whether each
    client's cycles are its own, the live clients' ids in connection order, and the
    problems presented."""

    cycle: int
    wire_time: int
    started: bool
    independent: bool
    live: tuple[int, ...]
    presented: int


def case_record(p: PendingCase, feed: Feed) -> CaseRecord:
    """The case log's record of a closed cycle of ``feed`` (its problem decoded where the
    feed holds it so; a compiled feed's record is written with the problem's line)."""
    facts = feed.facts(p.step)
    return CaseRecord(
        sequence=feed.id,
        feed=feed.number,
        step=p.step,
        role=facts.role,
        cycle=p.cycle,
        time=facts.time,
        client=p.client,
        problem=p.shown[0] if p.shown is not None else feed.decoded(p.step),
        action=action_of(p.body),
        executed=p.body is not None and p.executed is p.body,
        commands=tuple(logged_datagram(*c) for c in p.commands),
        answer=feed.answer(p.step),
        wall=p.wall,
        held=p.held,
        observer=p.observer,
    )
