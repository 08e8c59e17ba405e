"""A client's way through its sequences, cycle by cycle, sans-IO: what it answered (each
datagram taken in), the closing of a cycle (the case it made, held problems, silence), the
end of a sequence, and the step to the next problem (a queued sequence started when the last
one ended). Each call returns what it did. The only writer of a client's
:class:`~.client.Progress`."""

from __future__ import annotations

import attrs

from sequences.cases.caselog import SequenceEndRecord
from sequences.cases.problem import Action

from ..bridge.actions import action_of
from .client import Answers, Client
from .feeding import KEEP_BEHIND, FeedQueue, FeedState
from .results import PendingCase, SequenceEnded, SequenceStarted, Silent

__all__ = ["CycleClosed", "take_datagram", "close_cycle", "end_sequence", "leave", "advance", "settle_for"]


@attrs.frozen
class CycleClosed:
    """What closing a client's cycle made: records (its case, a sequence's end), notes,
    and how many problems it presented (0 or 1)."""

    records: tuple = ()
    notes: tuple = ()
    presented: int = 0


def take_datagram(c: Client, data: bytes, compressed: bool, datagram, body, now=None) -> bool:
    """A datagram the client sent (``body``: its first body command, or None), kept for the
    case record as received; whether it carried the answer to the problem shown (its first
    body command; for a held problem, the first after a see showed it:
    :meth:`~.client.Answers.offer`)."""
    a = c.progress.answers
    a.commands.append((data, compressed, datagram))
    if a.first_body is not None:
        return False
    presenting = c.progress.presenting
    held = presenting is not None and presenting[0].hold > 1
    return a.offer(body, held, now, c.seen, c.showing.seen_at)


def close_cycle(c: Client, wall: float, cycle: int, silence_report: int) -> CycleClosed:
    """Close the client's cycle: the answer to its problem becomes a pending case (unless
    the problem is held for another cycle: then the first body command over them all after
    a see showed it is the answer, :class:`~.client.Answers`), a finished sequence ends, a
    long silence is noted once."""
    executed = c.session.new_cycle()
    progress = c.progress
    if c.session.silent_cycles == 0:
        progress.silent_feeds.clear()
    a = progress.answers
    if c.progress.presenting is not None and a.held + 1 < c.progress.presenting[0].hold:
        a.held += 1
        if a.held_executed is None:
            a.held_executed = executed
        return CycleClosed()
    if a.held_executed is not None:
        executed = a.held_executed
    held, body, commands = a.held + 1, a.first_body, a.commands
    if body is None and not c.seen:
        body = a.early  # held with no see shown: the first body command over its cycles
    progress.answers = Answers()
    records: list = []
    notes: list = []
    presented = 0
    # what rcssserver's rules ran in the cycle, for a closed loop's next step
    progress.ran = _ran(executed, c.session.last_neck)
    if c.progress.presenting is not None:
        feed, step = c.progress.presenting
        looped, loop = c.showing.loop_shown
        shown = observer = None
        if looped is c.progress.presenting and loop is not None:
            shown, observer = loop.problem, loop.observer
        records.append(
            PendingCase(
                c.ref, feed.number, step, tuple(commands), body, executed, c.showing.wire_time, wall, held,
                shown, observer,
            )
        )
        feed.presented += 1
        presented = 1
        progress.presenting = None
        if feed.step >= len(feed.problems) and feed.state is FeedState.RUNNING:
            if c.session.silent_cycles:
                progress.silent_feeds.append(feed.number)
            record, note = end_sequence(c, True, cycle)
            records.append(record)
            notes.append(note)
            c.session.transition("end_sequence")
    session = c.session
    if session.silent_cycles >= silence_report and not progress.reported_silence and c.progress.feed:
        progress.reported_silence = True
        notes.append(Silent(c.id, session.silent_cycles, cycle))
    elif session.silent_cycles == 0:
        progress.reported_silence = False
    return CycleClosed(tuple(records), tuple(notes), presented)


def _ran(executed, neck: float) -> Action | None:
    """The action rcssserver's rules ran in a cycle: its body command, with the turn_neck
    among the others (None: neither)."""
    if executed is None and not neck:
        return None
    action = action_of(executed)
    return attrs.evolve(action, others=(("turn_neck", (neck,)),)) if neck else action


def settle_for(c: Client, feed, settle: int, lead_in: int) -> int:
    """Whole cycles since it connected the client is shown idle before ``feed`` starts.

    rcssserver never opens a game mid-play: a player connects before kick-off and is sent
    sense_body and see at time 0 (about 100 cycles of them in the recorded games) before the
    clock runs. Agents count on it: ORCA (CMUnited) does not parse a hear until it has acted
    once, and acts only once the stopped clock has run a cycle, so a first problem in
    play_on right after the init reply leaves it in before_kick_off with its clock stopped,
    moving in play_on and, at the next kick-off, spinning in its time arithmetic for good.
    So a sequence that opens in any other mode than before_kick_off is led in by ``lead_in``
    such cycles while the client's wire time is still 0; where it opens in another mode than
    play_on, the last of them is the kick-off taken (``Client.kick_off``: play_on at time 1,
    as rcssserver's game goes on from a kick-off), so that the agent meets that mode in play,
    not straight out of before_kick_off (ORCA misreads most of rcssserver 19's referee
    messages, free_kick_r among them, and would stay in before_kick_off with its clock
    stopped while the wire clock ran: a state in which it wedges at the next play_on)."""
    if not lead_in or c.showing.wire_time != 0 or not feed.problems:
        return settle
    return settle if _opening(feed) == "before_kick_off" else max(settle, lead_in)


def _opening(feed) -> str:
    """The play mode a feed's first problem is shown in."""
    return feed.sequence.header.start_play_mode or feed.facts(0).play_mode


def end_sequence(c: Client, complete: bool, cycle: int, reason=None):
    """The client's running sequence ends (whole or not): its end record and note."""
    feed = c.progress.feed
    feed.transition("finish" if complete else "abandon")
    record = SequenceEndRecord(
        feed.id, feed.number, complete, feed.presented, len(feed.problems), c.ref, reason
    )
    c.progress.feed = None
    return record, SequenceEnded(c.id, feed.number, feed.id, complete, feed.presented, cycle, reason)


def leave(c: Client, cycle: int, reason: str) -> tuple:
    """The client is gone: its running sequence ends incomplete (its end record and note,
    or nothing), and nothing is presented to it any more."""
    ended: tuple = ()
    if c.progress.feed is not None and c.progress.feed.state is FeedState.RUNNING:
        ended = end_sequence(c, False, cycle, reason)
    c.progress.presenting = None
    return ended


def advance(
    c: Client, queue: FeedQueue, cycle: int, settle: int = 0, lead_in: int = 0
) -> SequenceStarted | None:
    """The client's next problem (the same one while held), from the next sequence queued
    for it when none is running (once it has been shown ``settle`` whole cycles since it
    connected, or ``lead_in`` where the sequence opens mid-game and the client's clock
    has not left the kick-off: :func:`settle_for`); says when a sequence started."""
    progress = c.progress
    progress.kick_off = False  # a lead-in's kick-off is taken in one cycle
    if progress.answers.held:  # the same problem again
        return None
    started = None
    if c.progress.feed is None:
        feed = queue.take_for(c.slot.team, c.slot.unum, c.slot.side)
        if feed is None:
            return None
        wait = settle_for(c, feed, settle, lead_in)
        if wait and cycle <= c.pace.joined + wait:
            if wait > settle and cycle == c.pace.joined + wait and _opening(feed) != "play_on":
                progress.kick_off = True  # the lead-in's last cycle: the kick-off taken
            return None  # still settling in, or before its kick-off: shown idle
        queue.start(feed, c.id)
        progress.feed = feed
        c.session.transition("start_sequence")
        started = SequenceStarted(c.id, feed.number, feed.id, feed.sequence.header.team, feed.size, cycle)
    feed = progress.feed
    progress.presenting = (feed, feed.step)
    feed.step += 1
    feed.forget_behind(feed.step - 1 - KEEP_BEHIND)
    return started
