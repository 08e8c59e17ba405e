"""The presentation engine: start the daemon and the experts, present sequence files, keep
the experts alive until every sequence was presented whole, collect the case log.

``run``, ``acquire``, ``experiment`` and ``demo`` all present through :class:`Engine`, with
one set of options (:func:`add_expert_arguments`, read into the frozen
:class:`ExpertSettings`):

* the daemon is ``fakeserver serve`` on free loopback ports (:func:`start_daemon`), its log
  and the experts' in the engine's log folder;
* one :class:`~expert_adapters.adapter.AgentProcess` per place; with ``as_observed`` each
  expert is started once the sequences are queued, one at a time, so that the n-th init is
  placed at the n-th observed player its command line names;
* a file is fed a chunk at a time (the daemon reads and checks a file before it replies),
  the next while the last is presented; compiled files are fed whole, and :class:`Parts`
  (compiled files still being made: a campaign designing its next runs) as each comes; an
  expert that exits is started again (its sequence ends incomplete) and every sequence that
  ended incomplete is presented again, up to ``attempts`` times;
* ``restart_between``: fresh experts before every sequence but the first, each sequence fed
  on its own (as observed too), presented again when it ended incomplete.

A case log that cannot be written holds the daemon's clock (``docs/caselog.md``); the engine
says so once on its output and waits for it to go on.
"""

from __future__ import annotations

import collections
import contextlib
import queue
import sys
import time
from pathlib import Path

import attrs

from expert_adapters.adapter import AgentProcess, spec_from
from sequences.cases.seqfile import read_headers, read_sequences, write_sequences
from sequences.cases.storage import write_output
from sequences.cases.textfiles import is_header_line

from ..core.admission import next_place
from ..core.compiled import read_compiled
from ..daemon.control import ControlClient
from .expert_settings import (
    DEFAULT_TIMEOUT,
    ExpertPlace,
    ExpertSettings,
    Waiting,
    add_expert_arguments,
    demand_of,
    expert_places,
    expert_team,
    observed_places,
    settings_from_args,
    with_preset_options,
)
from .processes import ProgressBar, free_port, sigterm_as_interrupt, start_daemon, stop_daemon

__all__ = [
    "ExpertSettings",
    "Engine",
    "Parts",
    "Presented",
    "ProgressBar",
    "CHUNK_PROBLEMS",
    "DEFAULT_TIMEOUT",
    "add_expert_arguments",
    "settings_from_args",
    "free_port",
    "start_daemon",
    "stop_daemon",
    "sigterm_as_interrupt",
    "observed_places",
    "expert_places",
    "expert_team",
    "with_preset_options",
]

#: problems fed at a time (the next chunk goes in when fewer than half of one are left)
CHUNK_PROBLEMS = 4000
#: a compiled file (``fakeserver.core.compiled``): fed whole, not in chunks
COMPILED_SUFFIX = ".compiled"


class Parts:
    """Compiled files still being made, to present as each comes (a campaign designs its
    next runs while the first are presented): the maker puts each file (:meth:`put`), then
    closes (:meth:`close`), or fails with what went wrong (:meth:`fail`); the presenter
    takes them in order (:meth:`take`). One maker thread, one taker thread."""

    def __init__(self) -> None:
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.done = False  # closed, and every file taken
        self._error: BaseException | None = None

    def put(self, path: Path) -> None:
        self._queue.put(Path(path))

    def close(self) -> None:
        self._queue.put(None)

    def fail(self, exc: BaseException) -> None:
        self._error = exc
        self._queue.put(None)

    def take(self, wait: float = 0.0) -> list[Path]:
        """The files made since the last take, waiting up to ``wait`` seconds for the first
        of them ([] when none came; :attr:`done` once the maker closed and all were taken).
        What made the maker fail is raised here."""
        out: list[Path] = []
        while not self.done:
            try:
                item = self._queue.get(timeout=wait) if wait > 0 and not out else self._queue.get_nowait()
            except queue.Empty:
                break
            if item is None:
                self.done = True
                if self._error is not None:
                    raise self._error
                break
            out.append(item)
        return out


@attrs.frozen
class Presented:
    """What one :meth:`Engine.present` took."""

    sequences: int
    problems: int
    seconds: float
    restarts: int  # experts started again after they exited
    presented_again: int  # sequences presented again after an incomplete presentation
    unfinished: tuple[str, ...]  # sequences never presented whole (attempts used up)
    cycles: int = 0  # the daemon's cycles it took (synch mode: up to one problem per expert each)
    silenced: int = 0  # of the restarts, experts stopped as wedged (silent while presenting)
    moved: int = 0  # experts started again at another observed place (theirs had no more)


def _chunks(paths, folder: Path, size: int) -> tuple[list[Path], int]:
    """The files cut at sequence headers into files of about ``size`` problems each, in
    ``folder`` (lines copied, nothing parsed: the daemon checks them as it is fed); a file
    that is one chunk is given as it is; and how many problems there are."""
    out: list[Path] = []
    total = 0
    for path in paths:
        chunks: list[list[str]] = [[]]
        count = 0
        with Path(path).open(encoding="utf-8") as fh:
            for line in fh:
                if is_header_line(line):
                    if count >= size:
                        chunks.append([])
                        count = 0
                elif line.strip():
                    count += 1
                    total += 1
                chunks[-1].append(line)
        if len(chunks) == 1:
            out.append(Path(path))
            continue
        folder.mkdir(parents=True, exist_ok=True)
        for k, lines in enumerate(chunks, 1):
            p = folder / f"{Path(path).stem}.part-{k}.jsonl"
            write_output(p, "".join(lines))
            out.append(p)
    return out, total


class Engine:
    """The daemon and the experts for one case log; :meth:`present` sequence files.

    Each expert process is known by the client it became in the daemon (the id of the
    client that connected after it was started: experts are started one at a time), so a
    wedged one is stopped by what the daemon says of its client, and, as observed, each
    is placed at the observed place it was started for (the daemon's ``place`` request
    before its start, so that no feed starting meanwhile moves it)."""

    def __init__(self, settings: ExpertSettings, case_log: Path, logdir: Path, out=None,
                 game_log: Path | None = None, compiled: bool = False) -> None:  # fmt: skip
        """``compiled``: what is presented is compiled files (a campaign's), so the daemon
        starts no worker process to read sequence files (what it is fed again, a few
        sequences, is read on a thread of its own)."""
        self.settings = settings
        self.spec = spec_from(settings.expert, settings.expert_dir, settings.cwd, dict(settings.env) or None)
        self.case_log, self.logdir = Path(case_log), Path(logdir)
        self.out = out
        options = with_preset_options(self.spec.server_options, list(settings.rcss))
        self.options = [
            *(["--as-observed"] if settings.as_observed else []),
            *(["--relay-say"] if settings.relay_say else []),
            *(["--game-log", str(game_log)] if game_log is not None and settings.game_logs else []),
            *(["--compile-workers", "0"] if compiled else []),
            *options,
        ]
        self.agents: list[AgentProcess] = []
        #: where each expert (by its number) stands, and the client it became
        self.places: dict[int, ExpertPlace] = {}
        self.clients: dict[int, int] = {}
        self.restarts = 0
        self.silenced = 0  # experts stopped as wedged (silent while presenting)
        self.moved = 0  # experts started again at another observed place
        #: feeds a wedged expert finished while silent, to present again
        self.silent_feeds: list[int] = []
        self._server = None
        self._client: ControlClient | None = None
        self._port = 0
        self._said_held = False

    # -- lifetime --------------------------------------------------------------------------
    def __enter__(self) -> Engine:
        self.logdir.mkdir(parents=True, exist_ok=True)
        self._server, self._port, self._client = start_daemon(
            str(self.case_log), self.logdir, self.settings.clock, self.settings.time_scale, self.options
        )
        if self.settings.as_observed:  # the experts start once their places are known
            return self
        try:
            self._start(expert_places((), self.settings.players, self.settings.goalie_first))
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        for a in self.agents:
            a.stop()
        if self._client is not None:
            with contextlib.suppress(OSError):
                self._client.close()
        if self._server is not None:
            stop_daemon(self._server)

    def _start(self, places: list[ExpertPlace]) -> None:
        """An expert a place, started one at a time (each known by the client it became)."""
        for place in places:
            n = len(self.agents) + 1
            a = AgentProcess(
                self.spec, "127.0.0.1", self._port, self.settings.team, place.unum, place.goalie,
                self.logdir, n,
            )  # fmt: skip
            self.agents.append(a)
            self.places[n] = place
            self._launch(a)

    def _launch(self, agent: AgentProcess) -> None:
        """Start ``agent`` (again) at its place and wait until the daemon has its client."""
        place = self.places[agent.number]
        agent.args = (*agent.args[:3], place.unum, place.goalie)
        if self.settings.as_observed:
            self._request({"op": "place", "at": [place.text()]})
        known = {c["client"] for c in self.status()["clients"]}
        agent.start()
        self.clients[agent.number] = self._wait_new_client(known, agent)

    def _wait_new_client(self, known: set[int], agent: AgentProcess, seconds: float = 30.0) -> int:
        """The id of the client that connects after ``agent`` started."""
        deadline = time.monotonic() + seconds
        while True:
            new = [c for c in self.status()["clients"] if c["client"] not in known and c["state"] != "gone"]
            if new:
                return new[0]["client"]
            if not agent.running:
                raise RuntimeError(f"expert {agent.number} exited before connecting (see {self.logdir})")
            if time.monotonic() > deadline:
                raise RuntimeError(f"expert {agent.number} did not connect in {seconds:g} s (see {self.logdir})")
            time.sleep(0.02)

    def _stop_all(self) -> None:
        for a in self.agents:
            a.stop()
        self._wait_gone(self.agents)

    def _wait_gone(self, agents, seconds: float = 30.0) -> None:
        """Until the daemon has seen the clients of ``agents`` gone (their next send is
        refused): as observed, a fresh init must not find its place held by a ghost."""
        ids = {self.clients.get(a.number) for a in agents} - {None}
        deadline = time.monotonic() + seconds
        while any(c["client"] in ids and c["state"] != "gone" for c in self.status()["clients"]):
            if time.monotonic() > deadline:
                raise RuntimeError("the daemon did not see the stopped experts go")
            time.sleep(0.02)

    def _request(self, req: dict, timeout: float = 30.0) -> dict:
        reply = self._client.request(req, timeout=timeout)
        if not reply.get("ok", False):
            raise RuntimeError(f"the fake server refused {req['op']}: {reply.get('error')}")
        return reply

    def _feed(self, request: dict) -> list[dict]:
        if self.settings.hold > 1:
            request = {**request, "hold": self.settings.hold}
        return self._request(request, timeout=3600.0)["fed"]

    def _revive(self) -> None:
        """Start again every expert that exited, once the daemon has seen it gone."""
        dead = [a for a in self.agents if not a.running]
        if not dead:
            return
        exits = self.restarts - self.silenced + len(dead)  # wedged ones were stopped, not exits
        if exits > self.settings.max_restarts:
            raise RuntimeError(f"the experts exited {exits} times (see {self.logdir}/agent-*.err)")
        self._wait_gone(dead)
        for a in dead:
            self.restarts += 1
            self._launch(a)

    def _stop_wedged(self, status: dict) -> None:
        """Stop every expert that has been silent ``restart_silent`` cycles in a row while
        presenting: :meth:`_revive` starts it again, and its sequence, ended incomplete
        once the daemon sees it gone, is presented again, as are the ones it finished while
        silent (:attr:`silent_feeds`: answered by a wedged agent)."""
        limit = self.settings.restart_silent
        if not limit:
            return
        for c in status["clients"]:
            if c["state"] != "playing" or c["silent_cycles"] < limit:
                continue
            agent = self._agent_of(c["client"])
            if agent is not None and agent.running:
                print(
                    f"expert {agent.number} ({c['team']} {c['unum']}) silent for "
                    f"{c['silent_cycles']} cycles while presenting {c['sequence']}: started again",
                    file=self.out or sys.stderr,
                )
                self.silenced += 1
                self.silent_feeds += c.get("silent_feeds", [])
                agent.stop()

    def _agent_of(self, client: int) -> AgentProcess | None:
        """The expert process that became ``client`` in the daemon."""
        return next((a for a in self.agents if self.clients.get(a.number) == client), None)

    def _move(self, status: dict, unfed: dict) -> None:
        """As observed: an expert with nothing left at its place (none queued, none to be
        fed, none running on it) is started again at the place that waits most for one
        (:func:`~fakeserver.core.admission.next_place`), as a restart would place it."""
        if not self.settings.as_observed:
            return
        waiting = {tuple_place(d["place"]): (d["queued"], d["goalie"]) for d in status["places"]}
        for key, (count, goalie) in unfed.items():
            waiting[key] = (waiting.get(key, (0, goalie))[0] + count, goalie)
        if not waiting:
            return
        by_client = {c["client"]: c for c in status["clients"]}
        standing = collections.Counter(
            self.places[a.number].key for a in self.agents if a.running
        )
        demand = [Waiting(k, n, i, g) for i, (k, (n, g)) in enumerate(waiting.items())]
        for a in self.agents:
            c = by_client.get(self.clients.get(a.number))
            place = self.places[a.number]
            idle = c is not None and c["state"] != "gone" and c["sequence"] is None
            if not a.running or not idle or waiting.get(place.key, (0,))[0] > 0:
                continue
            standing[place.key] -= 1
            best = next_place(demand, standing)
            if best is None or best.feeds <= standing[best.place]:
                # nothing waits, or no more than the experts already there will take
                standing[place.key] += 1
                return
            a.stop()
            self._wait_gone([a])
            self.places[a.number] = ExpertPlace(*best.place, best.goalie)
            standing[best.place] += 1
            self.moved += 1
            self._launch(a)

    def _say_held(self, status: dict) -> None:
        """A case log that cannot be written holds the daemon: said once, while it lasts."""
        log = status.get("case_log") or {}
        if log.get("fault") and not self._said_held:
            self._said_held = True
            print(f"{log['message']}: presentation held until it can write again", file=self.out or sys.stderr)
        elif not log.get("fault"):
            self._said_held = False

    def status(self) -> dict:
        """The daemon's status, feeds counted (what the engine polls)."""
        return self._request({"op": "status", "feeds": "counts"})

    def status_all(self) -> dict:
        """The daemon's status with a summary per feed."""
        return self._request({"op": "status"})

    # -- presenting ------------------------------------------------------------------------
    def present(self, paths, progress=None, retry_dir: Path | None = None) -> Presented:
        """Every sequence of the files ``paths`` (one path or several) presented whole;
        ``progress(done, total)`` is called as problems are answered; the sequences
        presented again are written to ``retry_dir`` (default: the log folder)."""
        if not isinstance(paths, Parts):
            paths = [Path(paths)] if isinstance(paths, (str, Path)) else [Path(p) for p in paths]
        retry_dir = Path(retry_dir or self.logdir)
        t0 = time.monotonic()
        deadline = t0 + self.settings.timeout
        cycle0 = self.status()["cycle"]
        silenced0, moved0 = self.silenced, self.moved
        if self.settings.restart_between:
            if isinstance(paths, Parts):  # one by one: every file first
                parts, paths = paths, []
                while not parts.done:
                    paths += parts.take(wait=1.0)
            done = self._present_one_by_one(paths, progress, deadline)
        else:
            done = self._present_together(paths, progress, deadline, retry_dir)
        sequences, problems, restarts, presented_again, unfinished = done
        return Presented(
            sequences,
            problems,
            time.monotonic() - t0,
            restarts,
            presented_again,
            tuple(unfinished),
            self.status()["cycle"] - cycle0,
            self.silenced - silenced0,
            self.moved - moved0,
        )

    def _present_together(self, paths, progress, deadline, retry_dir):
        """Fed a chunk at a time, the next while the last is presented: the daemon deals each
        sequence to whichever expert is free (as observed: at its observed place)."""
        restarts0 = self.restarts
        base = self.status()["feed_counts"]["presented"]
        parts = None
        if isinstance(paths, Parts):  # compiled files as they are made
            parts, paths = paths, []
            while not paths and not parts.done:
                paths += parts.take(wait=min(1.0, max(0.01, deadline - time.monotonic())))
                if time.monotonic() > deadline:
                    raise RuntimeError("the sequences did not finish in time")
            if not paths:
                return 0, 0, 0, 0, []
        whole = parts is not None or all(p.suffix == COMPILED_SUFFIX for p in paths)
        if whole:  # compiled files: each taken whole by the daemon, in one request
            chunks, total = list(paths), 0
        else:
            chunks, total = _chunks(paths, retry_dir, CHUNK_PROBLEMS)
        #: as observed: what each chunk not fed yet holds for each place
        unfed = [_places_in(c) for c in chunks] if self.settings.as_observed and not whole else []
        mine: dict[int, str] = {}
        fed = 0

        def feed_next() -> None:
            nonlocal fed, total
            if unfed:
                unfed.pop(0)
            path = str(chunks.pop(0).resolve())
            reply = self._feed({"op": "feed", **({"compiled": path} if whole else {"path": path})})
            mine.update({f["feed"]: f["sequence"] for f in reply})
            fed += len(reply)
            if whole:
                total += sum(f["problems"] for f in reply)

        feed_next()
        while whole and chunks:
            feed_next()
        if not self.agents:  # as observed: each at an observed place of the sequences
            headers = [s.header for p in paths for s in sequences_of(p)] if whole else [
                h for p in paths for h in read_headers(p)
            ]
            self._start(expert_places(headers, self.settings.players, self.settings.goalie_first))
        tries: dict[str, int] = {}
        handled: set[int] = set()
        unfinished: list[str] = []
        presented_again = retry_no = 0
        while True:
            status = self.status()
            self._say_held(status)
            counts = status["feed_counts"]
            if progress is not None:
                progress(min(total, counts["presented"] - base), total)
            again = []
            ended = [f["feed"] for f in counts["incomplete"]] + self.silent_feeds
            self.silent_feeds = []
            for number in ended:
                if number in mine and number not in handled:
                    handled.add(number)
                    seq = mine[number]
                    (again if tries.get(seq, 1) < self.settings.attempts else unfinished).append(seq)
            if again:
                retry_no += 1
                retry = retry_dir / f"{paths[0].stem}.again-{retry_no}.jsonl"
                retry.parent.mkdir(parents=True, exist_ok=True)
                wanted = set(again)
                write_sequences(retry, [s for p in paths for s in sequences_of(p) if s.id in wanted])
                for f in self._feed({"op": "feed", "path": str(retry.resolve())}):
                    mine[f["feed"]] = f["sequence"]
                    tries[f["sequence"]] = tries.get(f["sequence"], 1) + 1
                    total += f["problems"]
                presented_again += len(again)
            elif chunks and counts["waiting"] < CHUNK_PROBLEMS // 2:
                feed_next()
                continue
            elif parts is not None and not parts.done and (made := parts.take()):
                paths += made  # (sequences presented again are looked for in them too)
                chunks += made
                while chunks:
                    feed_next()
                continue
            elif (
                not chunks
                and (parts is None or parts.done)
                and counts["states"]["queued"] == 0
                and counts["states"]["running"] == 0
            ):
                break
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError("the sequences did not finish in time")
            self._stop_wedged(status)
            self._revive()
            if not again:  # what was fed again is in the next status's places
                self._move(status, _summed(unfed))
            # until every feed is finished (at once, so that a synch-mode daemon does not run
            # idle cycles meanwhile), or a moment passed to look again: sooner while chunks
            # wait to be fed
            wait = min(0.2 if chunks or (parts is not None and not parts.done) else 1.0, left)
            idle = counts["states"]["queued"] == 0 and counts["states"]["running"] == 0
            if parts is not None and not parts.done and idle:
                # everything fed is presented, the next part is being made: wait for it
                # (the daemon's wait would return at once)
                made = parts.take(wait=wait)
                paths += made
                chunks += made
                continue
            self._client.request({"op": "wait", "timeout": wait, "feeds": "none"}, timeout=wait + 30)
        return fed, total, self.restarts - restarts0, presented_again, unfinished

    def _present_one_by_one(self, paths, progress, deadline):
        """Fresh experts before every sequence but the first; each sequence presented again
        (after fresh experts) while it ends incomplete, up to ``attempts`` times."""
        from sequences.cases.seqfile import sequence_to_lines

        seqs = [s for p in paths for s in sequences_of(p)]
        total = sum(len(s) for s in seqs)
        done = presented_again = 0
        restarts0 = self.restarts
        unfinished: list[str] = []
        first = True
        for seq in seqs:
            for attempt in range(1, self.settings.attempts + 1):
                if not first:
                    self._stop_all()
                # queued before the fresh experts connect: as observed, each init is placed
                # at this sequence's observed player
                self._feed({"op": "feed", "sequence": list(sequence_to_lines(seq))})
                places = expert_places([seq.header], self.settings.players, self.settings.goalie_first)
                if not self.agents:  # as observed, the first: the places its command lines name
                    self._start(places)
                elif not first:
                    if self.settings.as_observed:
                        self.places.update({a.number: p for a, p in zip(self.agents, places, strict=True)})
                    for a in self.agents:
                        self._launch(a)
                first = False
                state = self._wait_sequence(seq.id, deadline)
                if state == "done":
                    break
                if attempt < self.settings.attempts:
                    presented_again += 1
                else:
                    unfinished.append(seq.id)
            done += len(seq)
            if progress is not None:
                progress(done, total)
        return len(seqs), total, self.restarts - restarts0, presented_again, unfinished

    def _wait_sequence(self, seq_id: str, deadline: float) -> str:
        """Until the last feed of ``seq_id`` is done or incomplete (experts that exit are
        started again meanwhile); its state."""
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise RuntimeError("the sequences did not finish in time")
            reply = self._client.request(
                {"op": "wait", "sequence": seq_id, "timeout": min(1.0, left)}, timeout=min(1.0, left) + 30
            )
            if not reply.get("timed_out"):
                return reply["feeds"][-1]["state"]
            status = self.status()
            self._say_held(status)
            self._stop_wedged(status)
            self._revive()


def sequences_of(path: Path) -> list:
    """A sequence file's sequences (problems held as lines), or a compiled file's."""
    if path.suffix == COMPILED_SUFFIX:
        return read_compiled(path)
    return read_sequences(path, compact=True)


def tuple_place(text: str) -> tuple[str, int]:
    side, _, unum = text.partition(":")
    return side, int(unum)


def _places_in(path: Path) -> dict:
    """The observed places of a sequence file's headers: place -> (sequences, goalie)."""
    from sequences.cases.seqfile import read_headers

    return {w.place: (w.feeds, w.goalie) for w in demand_of(read_headers(path))}


def _summed(chunks) -> dict:
    """Place -> (sequences, goalie) over the chunks not fed yet."""
    total: dict = {}
    for chunk in chunks:
        for key, (n, goalie) in chunk.items():
            total[key] = (total.get(key, (0, goalie))[0] + n, goalie)
    return total
