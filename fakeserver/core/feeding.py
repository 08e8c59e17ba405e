"""Sequences waiting and running: the feed queue, and problems prepared for the wire.

A :class:`Feed` is one sequence handed to the daemon, addressed to a client (team and unum)
or to any free client. What each problem needs on the wire is built before its cycle and
kept: the see text after the time (per protocol version and quality), the base sense_body,
the case log's JSON of the problem. :meth:`Feed.prepare` builds them for the versions
expected, when the sequence is fed (in a worker thread); anything else is built on first
use. The per-cycle path only prepends ``(see T`` and fills in the counters.
"""

from __future__ import annotations

import collections
import enum
import json

import attrs

from sequences.cases.problem import Problem, Sequence
from sequences.cases.scene_json import action_line
from sequences.cases.seqfile import CompactProblems, problem_to_json

from ..bridge.render import low_quality, see_tail, sense_body_event
from ..protocol import SenseBody, SenseBodyTemplate
from .compiled import CompiledProblems, Facts, facts_of

__all__ = [
    "Feed",
    "FeedQueue",
    "FeedState",
    "Place",
    "PlaceDemand",
    "place_of",
    "prepare_feeds",
    "feed_counts",
    "FEED_TRANSITIONS",
]


class FeedState(enum.Enum):
    QUEUED = "queued"  # waiting for a client
    RUNNING = "running"  # being presented to its client
    DONE = "done"  # every problem presented
    INCOMPLETE = "incomplete"  # its client went away first

    @property
    def finished(self) -> bool:
        return self in (FeedState.DONE, FeedState.INCOMPLETE)


#: the only changes a feed's state makes (as :data:`fakeserver.core.session.TRANSITIONS`)
FEED_TRANSITIONS: dict[tuple[FeedState, str], FeedState] = {
    (FeedState.QUEUED, "start"): FeedState.RUNNING,
    (FeedState.RUNNING, "finish"): FeedState.DONE,
    (FeedState.RUNNING, "abandon"): FeedState.INCOMPLETE,
}


#: problems prepared when a feed is queued; the rest in the cycles before theirs
PREPARE_AHEAD = 64
#: what was prepared is let go in steps of this many problems, a few cycles behind
FORGET_EVERY = 64
#: how many problems behind the one presented stay prepared (its case record is written in
#: the next cycle)
KEEP_BEHIND = 4


@attrs.define
class Feed:
    """One sequence in the daemon: queued, running, done or incomplete."""

    number: int
    sequence: Sequence
    source: str  # file path or "inline"
    to: tuple[str, int] | None = None  # (team, unum); None: any free client
    #: cycles each problem is shown for, the answer taken over them (``--hold``)
    hold: int = 1
    _state: FeedState = FeedState.QUEUED
    client: int | None = None
    step: int = 0  # the next problem to present
    presented: int = 0
    _tails: dict = attrs.Factory(dict)
    _bodies: dict = attrs.Factory(dict)
    _json: dict = attrs.Factory(dict)
    _templates: dict = attrs.Factory(dict)
    _facts: dict = attrs.Factory(dict)
    #: how many problems it has (kept when a finished feed lets its problems go)
    size: int = attrs.field(init=False)
    _compiled: bool = attrs.field(init=False, default=False)
    #: the steps behind this one hold nothing prepared any more (:meth:`forget_behind`)
    _kept_from: int = 0

    def __attrs_post_init__(self) -> None:
        self.size = len(self.sequence.problems)
        self._compiled = isinstance(self.sequence.problems, CompiledProblems)

    @property
    def id(self) -> str:
        return self.sequence.header.id

    @property
    def state(self) -> FeedState:
        return self._state

    def transition(self, event: str) -> FeedState:
        """Change state by ``event`` (``start``, ``finish``, ``abandon``); anything the table
        does not allow raises."""
        new = FEED_TRANSITIONS.get((self._state, event))
        if new is None:
            raise ValueError(f"feed {self.number} ({self.id}): no {event!r} when {self._state.value}")
        self._state = new
        return new

    @property
    def problems(self) -> tuple[Problem, ...]:
        return self.sequence.problems

    @property
    def compiled(self) -> bool:
        """Its problems were compiled for the wire (:mod:`.compiled`)."""
        return self._compiled

    def facts(self, step: int) -> Facts:
        """What presenting problem ``step`` needs of it besides its texts."""
        problems = self.problems
        if self.compiled:
            return problems.facts(step)
        f = self._facts.get(step)
        if f is None:
            following = problems[step + 1] if step + 1 < len(problems) else None
            f = self._facts[step] = facts_of(problems[step], following)
        return f

    def answer(self, step: int):
        """The known answer of problem ``step`` (an Action), or None."""
        return self.problems.answer(step) if self.compiled else self.problems[step].answer

    def answer_json(self, step: int) -> str:
        """The known answer of problem ``step`` as the case log writes it (``null``: none)."""
        if self.compiled:
            text = self.problems.answer_json(step)
            return "null" if text is None else text
        answer = self.problems[step].answer
        return "null" if answer is None else action_line(answer)

    def decoded(self, step: int) -> Problem | None:
        """Problem ``step`` where it is at hand decoded (not for a compiled feed: its case
        record is written from its line)."""
        return None if self.compiled else self.problems[step]

    def tail(self, step: int, version: int, low: bool = False) -> str | None:
        """The prepared see text (after the time) of problem ``step`` for ``version``, or None
        if the problem has no see. Compiled, or rendered on first use and kept."""
        if self.compiled and not low:
            try:
                return self.problems.tail(step, version)
            except KeyError:
                pass  # a version not compiled: made from the decoded problem
        key = (step, version, low)
        tail = self._tails.get(key)
        if tail is None:
            objects = self.problems[step].scene.objects
            if objects is None:
                return None
            tail = see_tail(low_quality(objects) if low else objects, version)
            self._tails[key] = tail
        return tail

    def base_sense_body(self, step: int) -> SenseBody:
        """The problem's body sense as a sense_body event (time 0), built once."""
        event = self._bodies.get(step)
        if event is None:
            event = self._bodies[step] = sense_body_event(0, self.problems[step].scene.body)
        return event

    def sense_body_template(self, step: int, version: int) -> SenseBodyTemplate:
        """The problem's sense_body for ``version`` with the counters left open, built once."""
        if self.compiled:
            try:
                return self.problems.template(step, version)
            except KeyError:
                pass
        key = (step, version)
        template = self._templates.get(key)
        if template is None:
            template = SenseBodyTemplate.of(self.base_sense_body(step), version)
            self._templates[key] = template
        return template

    def ball_dist(self, step: int) -> float | None:
        """The ball's distance in the problem's see (a kick counts only within the kickable
        area), or None."""
        return self.facts(step).ball_dist

    def recorded_kick_ran(self, step: int) -> bool | None:
        """Whether the observed player's kick in this problem ran on the real server, where
        the recording says: its answer is a kick and the next problem, the next recorded
        cycle, has the kick counter (True: the counter went up). None where it cannot say
        (then the ball's distance in the last see decides)."""
        return self.facts(step).kick_ran

    def problem_json(self, step: int) -> str:
        """The problem as its sequence-file JSON text, for the case log, built once."""
        text = self._json.get(step)
        if text is None:
            if self.compact:
                text = self.problems.line(step)  # the checked line itself: no second encoding
            else:
                text = json.dumps(problem_to_json(self.problems[step], step), separators=(",", ":"))
            self._json[step] = text
        return text

    @property
    def compact(self) -> bool:
        """Its problems are held as their JSON lines (:class:`~sequences.cases.seqfile.CompactProblems`)."""
        return isinstance(self.sequence.problems, CompactProblems)  # compiled ones too

    def prepare(self, versions) -> None:
        """Build the problems' case-log JSON, base sense_body and, for each protocol version
        in ``versions``, their see text (normal quality): all of them for a feed whose
        problems are held decoded; for one held as lines (:attr:`compact`) the first
        ``PREPARE_AHEAD``, the rest made as its step comes (each accessor makes what it
        lacks) and let go behind (:meth:`forget_behind`)."""
        self.prepare_first(len(self.problems) if not self.compact else PREPARE_AHEAD, versions)

    def prepare_first(self, n: int, versions) -> None:
        """:meth:`prepare` for the first ``n`` problems only (a compiled feed has it all)."""
        if self.compiled:
            return
        for step in range(min(n, len(self.problems))):
            self.problem_json(step)
            self.base_sense_body(step)
            self.facts(step)
            for version in versions:
                self.tail(step, version)
                self.sense_body_template(step, version)

    def forget_behind(self, step: int) -> None:
        """Let go of what was prepared for the problems before ``step`` (the case log has
        written them: at most a cycle or two behind the one presented); a feed held decoded
        keeps everything until it is retired."""
        if step - self._kept_from < FORGET_EVERY or not self.compact:
            return
        for cache in (self._tails, self._templates):
            for key in [k for k in cache if k[0] < step]:
                del cache[key]
        for cache in (self._bodies, self._json, self._facts):
            for key in [k for k in cache if k < step]:
                del cache[key]
        self._kept_from = step

    def retire(self) -> None:
        """A finished feed keeps its summary only: its problems and all made of them go."""
        self.sequence = attrs.evolve(self.sequence, problems=())
        self._compiled = False
        for cache in (self._tails, self._templates, self._bodies, self._json, self._facts):
            cache.clear()

    def summary(self) -> dict:
        return {
            "feed": self.number,
            "sequence": self.id,
            "source": self.source,
            "to": None if self.to is None else f"{self.to[0]}:{self.to[1]}",
            "state": self.state.value,
            "client": self.client,
            "problems": self.size,
            "presented": self.presented,
            **({"hold": self.hold} if self.hold > 1 else {}),
        }


#: where an observed player stood: (side, unum)
Place = tuple[str, int]


def prepare_feeds(feeds, versions, ahead: int) -> None:
    """Build what the feeds' problems need on the wire before their cycles (off the loop's
    thread: it touches only these feeds, not yet queued): a feed held decoded whole, of
    those held as lines the first ``ahead`` problems over all of them (thousands of short
    sequences: the rest are made as their steps come). ``versions[i]``: the protocol
    versions feed i is likely shown in (:meth:`~.servercore.ServerCore.versions_for`)."""
    for f, v in zip(feeds, versions, strict=True):
        if not f.compact:
            f.prepare(v)
        elif ahead > 0:
            f.prepare_first(ahead, v)
            ahead -= min(ahead, f.size)


def feed_counts(feeds) -> dict:
    """The feeds counted by state, the problems presented, fed and still to present (of the
    feeds not finished), and the incomplete feeds' summaries (what a campaign polls, without
    a line per feed)."""
    counts = collections.Counter(f.state.value for f in feeds)
    return {
        "states": {s: counts.get(s, 0) for s in ("queued", "running", "done", "incomplete")},
        "presented": sum(f.presented for f in feeds),
        "problems": sum(f.size for f in feeds),
        "waiting": sum(f.size - f.presented for f in feeds if not f.state.finished),
        "incomplete": [f.summary() for f in feeds if f.state is FeedState.INCOMPLETE],
    }


def place_of(feed: Feed) -> Place | None:
    """The observed player's place of a feed's sequence, or None where its header names none."""
    h = feed.sequence.header
    return None if h.unum is None else (h.side, h.unum)


@attrs.frozen
class PlaceDemand:
    """The queued feeds of one observed place: how many, the first one's number (the order
    they were fed in), whether its observed player is a goalie, and its observed game's setup."""

    place: Place
    feeds: int
    first: int
    goalie: bool
    game: dict | None


@attrs.define
class FeedQueue:
    """Every feed the daemon was given, in order; the queued ones also by addressee, so that
    finding a client's next feed does not walk a campaign's thousands of finished ones.

    ``by_place`` (the daemon's ``--as-observed``): a feed that is not addressed goes only to
    a client standing at its observed player's place (side and unum; several clients may
    stand at one place, each in a game of its own), and to anyone where its header names no
    observed player. Otherwise any free client takes it, in the order fed."""

    by_place: bool = False
    _feeds: list[Feed] = attrs.Factory(list)
    _next: int = 1
    #: queued feeds (and some that have started since: skipped when met) by addressee, in
    #: the order they were queued
    _waiting_to: dict = attrs.Factory(dict)
    _waiting_any: collections.deque = attrs.Factory(collections.deque)
    #: ``by_place``: the unaddressed queued feeds of each observed place
    _waiting_at: dict = attrs.Factory(dict)
    _by_number: dict = attrs.Factory(dict)
    _by_id: dict = attrs.Factory(dict)
    #: every feed before this index is finished (finished is final)
    _finished_before: int = 0

    def new(
        self, sequence: Sequence, source: str, to: tuple[str, int] | None, hold: int = 1
    ) -> Feed:
        """A numbered feed, not queued yet (to be prepared first)."""
        feed = Feed(self._next, sequence, source, to, hold)
        self._next += 1
        return feed

    @property
    def feeds(self) -> tuple[Feed, ...]:
        """Every feed, in the order they were queued (read-only: the queue keeps indexes)."""
        return tuple(self._feeds)

    def enqueue(self, feed: Feed) -> Feed:
        self._feeds.append(feed)
        place = place_of(feed) if self.by_place else None
        if feed.to is not None:
            self._waiting_to.setdefault(feed.to, collections.deque()).append(feed)
        elif place is not None:
            self._waiting_at.setdefault(place, collections.deque()).append(feed)
        else:
            self._waiting_any.append(feed)
        self._by_number[feed.number] = feed
        self._by_id.setdefault(feed.id, []).append(feed)
        return feed

    @staticmethod
    def _first_queued(waiting: collections.deque | None) -> Feed | None:
        while waiting:
            if waiting[0].state is FeedState.QUEUED:
                return waiting[0]
            waiting.popleft()  # started: it never waits again
        return None

    def take_for(self, team: str, unum: int, side: str | None = None) -> Feed | None:
        """The first queued feed addressed to (team, unum); else the first not addressed
        that the client may take: with ``by_place``, the first of its place (``side``,
        ``unum``) or of no place, whichever was fed first; else the first."""
        feed = self._first_queued(self._waiting_to.get((team, unum)))
        if feed is not None:
            return feed
        anyone = self._first_queued(self._waiting_any)
        if not self.by_place:
            return anyone
        mine = self._first_queued(self._waiting_at.get((side, unum)))
        if mine is None or (anyone is not None and anyone.number < mine.number):
            return anyone
        return mine

    def start(self, feed: Feed, client: int) -> None:
        """``feed`` starts on ``client`` (taken by :meth:`take_for`)."""
        feed.transition("start")
        feed.client = client

    def demand(self) -> list[PlaceDemand]:
        """``by_place``: the observed places with unaddressed feeds queued, in the order
        their first queued feed was fed."""
        out = []
        for place, waiting in self._waiting_at.items():
            queued = [f for f in waiting if f.state is FeedState.QUEUED]
            if queued:
                h = queued[0].sequence.header
                out.append(PlaceDemand(place, len(queued), queued[0].number, h.goalie, dict(h.extra).get("game")))
        return sorted(out, key=lambda d: d.first)

    def get(self, number: int) -> Feed | None:
        """Feed ``number`` (None: no such feed)."""
        return self._by_number.get(number)

    def retire(self, number: int) -> None:
        """Feed ``number`` is finished and its records made: keep its summary only."""
        feed = self._by_number.get(number)
        if feed is not None and feed.state.finished:
            feed.retire()

    def all_finished(self) -> bool:
        """Every feed is done or incomplete (amortised O(1): finished feeds are passed once)."""
        feeds, i = self._feeds, self._finished_before
        while i < len(feeds) and feeds[i].state.finished:
            i += 1
        self._finished_before = i
        return i == len(feeds)

    def by_id(self, sequence_id: str) -> list[Feed]:
        return list(self._by_id.get(sequence_id, ()))
