"""Presenting a campaign's sequences: the daemon and N experts, kept alive until every
sequence has been presented whole.

:class:`Presenter` starts ``fakeserver serve`` and the experts (as ``fakeserver run``
does), feeds a sequence file (the daemon deals each sequence to whichever expert is free),
and watches: an expert that exits is started again (its client is gone, so the sequence it
was shown ends incomplete), and every sequence that ended incomplete is presented again
(up to ``attempts`` times). The counts of both go into the campaign's report.
"""

from __future__ import annotations

import time
from pathlib import Path

import attrs

from expert_adapters.adapter import AgentProcess, AgentSpec
from sequences.seqfile import read_sequences, write_sequences
from sequences.storage import write_output

from .run import _observed_places, _wait_live, _with_preset_options, start_daemon, stop_daemon

__all__ = ["Presenter", "Presented", "CHUNK_PROBLEMS"]

#: problems fed at a time (the next chunk goes in when fewer than half of one are left)
CHUNK_PROBLEMS = 4000


def _chunks(path: Path, folder: Path, size: int) -> tuple[list[Path], int]:
    """``path`` cut at sequence headers into files of about ``size`` problems each, in
    ``folder`` (lines copied, nothing parsed: the daemon checks them as it is fed); one file
    is ``path`` itself; and how many problems there are."""
    chunks: list[list[str]] = [[]]
    count = total = 0
    with Path(path).open(encoding="utf-8") as fh:
        for line in fh:
            if line.startswith('{"kind":"sequence"'):
                if count >= size:
                    chunks.append([])
                    count = 0
            elif line.strip():
                count += 1
                total += 1
            chunks[-1].append(line)
    if len(chunks) == 1:
        return [Path(path)], total
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for k, lines in enumerate(chunks, 1):
        p = folder / f"{Path(path).stem}.part-{k}.jsonl"
        write_output(p, "".join(lines))
        out.append(p)
    return out, total


@attrs.frozen
class Presented:
    """What one :meth:`Presenter.present` took."""

    sequences: int
    problems: int
    seconds: float
    restarts: int  # experts started again after they exited
    represented: int  # sequences presented again after an incomplete presentation
    unfinished: tuple[str, ...]  # sequences never presented whole (attempts used up)
    cycles: int = 0  # the daemon's cycles it took (synch mode: up to one problem per expert each)


class Presenter:
    def __init__(
        self,
        spec: AgentSpec,
        players: int,
        case_log: Path,
        logdir: Path,
        *,
        team: str = "Expert",
        clock: str = "synch",
        time_scale: float = 1.0,
        rcss: list[str] | None = None,
        goalie_first: bool = False,
        restart_between: bool = False,
        as_observed: bool = False,
        attempts: int = 3,
        max_restarts: int = 10,
    ) -> None:
        self.spec, self.players = spec, players
        self.case_log, self.logdir = Path(case_log), Path(logdir)
        self.team, self.clock, self.time_scale = team, clock, time_scale
        self.rcss = _with_preset_options(spec.server_options, rcss or [])
        self.goalie_first, self.restart_between = goalie_first, restart_between
        self.as_observed = as_observed
        if as_observed:
            self.rcss = ["--as-observed", *self.rcss]
        self.attempts, self.max_restarts = attempts, max_restarts
        self.agents: list[AgentProcess] = []
        self.restarts = 0
        self._server = None
        self._client = None

    # -- lifetime --------------------------------------------------------------------------
    def __enter__(self) -> Presenter:
        self.logdir.mkdir(parents=True, exist_ok=True)
        self._server, port, self._client = start_daemon(
            str(self.case_log), self.logdir, self.clock, self.time_scale, self.rcss
        )
        self._port = port
        if self.as_observed:  # the experts start once the first sequences are queued
            return self
        try:
            self._start([(n + 1, n == 0 and self.goalie_first) for n in range(self.players)])
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _start(self, places: list[tuple[int, bool]]) -> None:
        for n, (unum, goalie) in enumerate(places):
            a = AgentProcess(
                self.spec, "127.0.0.1", self._port, self.team, unum, goalie, self.logdir, n + 1
            )
            self.agents.append(a)
            a.start()
            if self.as_observed:
                # one at a time: the n-th init takes the n-th observed player, the one its
                # command line ({unum}, {goalie}) names
                _wait_live(self._client, self.agents, n + 1, self.logdir)
        _wait_live(self._client, self.agents, self.players, self.logdir)

    def __exit__(self, *exc) -> None:
        for a in self.agents:
            a.stop()
        if self._client is not None:
            self._client.close()
        if self._server is not None:
            stop_daemon(self._server)

    def _request(self, req: dict, timeout: float = 30.0) -> dict:
        reply = self._client.request(req, timeout=timeout)
        if not reply.get("ok", False):
            raise RuntimeError(f"the fake server refused {req['op']}: {reply.get('error')}")
        return reply

    def _revive(self) -> None:
        """Start again every expert that exited."""
        for a in self.agents:
            if not a.running:
                if self.restarts >= self.max_restarts:
                    raise RuntimeError(
                        f"the experts exited {self.restarts} times (see {self.logdir}/agent-*.err)"
                    )
                self.restarts += 1
                a.start()

    def _restart_all(self) -> None:
        for a in self.agents:
            a.stop()
        _wait_live(self._client, [], 0, self.logdir)
        for a in self.agents:
            a.start()
        _wait_live(self._client, self.agents, self.players, self.logdir)

    # -- presenting ------------------------------------------------------------------------
    def present(
        self, path: Path, progress=None, timeout: float = 86400.0, retry_dir: Path | None = None
    ) -> Presented:
        """Every sequence of ``path`` presented whole; ``progress(done, total)`` is called as
        problems are answered; the sequences presented again are written to ``retry_dir``
        (default: beside ``path``)."""
        t0 = time.monotonic()
        deadline = t0 + timeout
        restarts0 = self.restarts
        if self.restart_between:
            if self.as_observed:
                raise ValueError(
                    "--restart-between and --as-observed do not go together in a campaign"
                )
            return self._present_one_by_one(Path(path), progress, deadline, t0)
        status0 = self._request({"op": "status", "feeds": "counts"})
        cycle0, base = status0["cycle"], status0["feed_counts"]["presented"]
        # fed a chunk at a time, the next while the last is presented: the daemon reads and
        # checks a file before it replies (seconds for thousands of sequences)
        chunks, total = _chunks(Path(path), Path(retry_dir or Path(path).parent), CHUNK_PROBLEMS)
        mine: dict[int, str] = {}
        fed = 0

        def feed_next() -> None:
            nonlocal fed
            reply = self._request(
                {"op": "feed", "path": str(chunks.pop(0).resolve())}, timeout=3600.0
            )
            mine.update({f["feed"]: f["sequence"] for f in reply["fed"]})
            fed += len(reply["fed"])

        feed_next()
        if not self.agents:  # as observed: placed at the queued sequences' observed players
            self._start(_observed_places([str(path)], self.players, self.goalie_first))
        tries: dict[str, int] = {}
        handled: set[int] = set()
        unfinished: list[str] = []
        represented = 0
        retry_no = 0
        while True:
            counts = self._counts()
            if progress is not None:
                progress(min(total, counts["presented"] - base), total)
            states = counts["states"]
            again = []
            for f in counts["incomplete"]:
                if f["feed"] in mine and f["feed"] not in handled:
                    handled.add(f["feed"])
                    seq = mine[f["feed"]]
                    if tries.get(seq, 1) < self.attempts:
                        again.append(seq)
                    else:
                        unfinished.append(seq)
            if again:
                retry_no += 1
                retry = (
                    Path(retry_dir or Path(path).parent)
                    / f"{Path(path).stem}.again-{retry_no}.jsonl"
                )
                retry.parent.mkdir(parents=True, exist_ok=True)
                wanted = set(again)
                write_sequences(
                    retry, [s for s in read_sequences(path, compact=True) if s.id in wanted]
                )
                for f in self._request(
                    {"op": "feed", "path": str(retry.resolve())}, timeout=3600.0
                )["fed"]:
                    mine[f["feed"]] = f["sequence"]
                    tries[f["sequence"]] = tries.get(f["sequence"], 1) + 1
                    total += f["problems"]
                represented += len(again)
            elif chunks and counts["waiting"] < CHUNK_PROBLEMS // 2:
                feed_next()
                continue
            elif not chunks and states["queued"] == 0 and states["running"] == 0:
                break
            if time.monotonic() > deadline:
                raise RuntimeError("the sequences did not finish in time")
            self._revive()
            time.sleep(0.2)
        cycles = self._request({"op": "status", "feeds": "counts"})["cycle"] - cycle0
        return Presented(
            fed,
            total,
            time.monotonic() - t0,
            self.restarts - restarts0,
            represented,
            tuple(unfinished),
            cycles,
        )

    def _present_one_by_one(self, path: Path, progress, deadline: float, t0: float) -> Presented:
        """``restart_between``: fresh experts before each sequence (but the first)."""
        from sequences.seqfile import sequence_to_lines

        seqs = read_sequences(path, compact=True)
        total = sum(len(s) for s in seqs)
        done = 0
        restarts0 = self.restarts
        for k, seq in enumerate(seqs):
            if k:
                self._restart_all()
            self._request({"op": "feed", "sequence": list(sequence_to_lines(seq))})
            reply = self._client.request(
                {
                    "op": "wait",
                    "sequence": seq.id,
                    "timeout": max(1.0, deadline - time.monotonic()),
                },
                timeout=max(1.0, deadline - time.monotonic()) + 5,
            )
            if reply.get("timed_out"):
                raise RuntimeError("the sequences did not finish in time")
            done += len(seq)
            if progress is not None:
                progress(done, total)
        return Presented(len(seqs), total, time.monotonic() - t0, self.restarts - restarts0, 0, ())

    def _counts(self) -> dict:
        return self._request({"op": "status", "feeds": "counts"})["feed_counts"]
