"""The experts spread over several daemons: :class:`Engines`, an :class:`~.engine.Engine`
a daemon, each with its share of the experts and of the sequences, presenting at once.

Each expert is in a game of its own, so nothing binds one daemon's experts to another's:
splitting them over processes puts the daemons' work on as many cores as there are, where
one daemon, serving every expert in turn, is the limit. Measured on this project's 2-core
machine with helios-base (the 2 x 100 run-in campaign, 11,032 problems): two daemons with an
expert each present 2,760-2,870 problems a second together where one daemon with both
presents 1,540-1,980.

The sequences are shared out, each to the daemon with the fewest problems for each of its
experts, and each daemon places its experts where its share was observed; daemon k writes
its own case log (the first the case log named, the others beside it: ``cases.d2.jsonl``,
:func:`case_logs_of`), its own logs and game logs in a folder ``daemon-k``.
"""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path

import attrs

from sequences.cases.seqfile import write_sequences

from ..core.compiled import CompiledProblems, write_compiled
from .common import usable_cores
from .engine import COMPILED_SUFFIX, Engine, Parts, Presented, sequences_of
from .expert_settings import ExpertSettings

__all__ = ["Engines", "daemons_for", "case_logs_of", "daemon_case_log"]


def daemons_for(settings: ExpertSettings, cores: int | None = None) -> int:
    """How many daemons present for ``settings``: its ``daemons``, else one a core while
    there are experts for them (one daemon an expert at most)."""
    if settings.daemons is not None:
        return max(1, min(settings.daemons, settings.players))
    return max(1, min(settings.players, cores or usable_cores()))


def daemon_case_log(case_log: Path, k: int) -> Path:
    """Daemon ``k``'s case log (from 1): the one named, then ``NAME.dK.jsonl`` beside it."""
    case_log = Path(case_log)
    return case_log if k == 1 else case_log.with_name(f"{case_log.stem}.d{k}{case_log.suffix}")


def case_logs_of(case_log: Path) -> list[Path]:
    """A case log and those of the other daemons that presented beside it, in order."""
    case_log = Path(case_log)
    found = []
    for p in case_log.parent.glob(f"{case_log.stem}.d*{case_log.suffix}"):
        k = p.name[len(case_log.stem) + 2 : len(p.name) - len(case_log.suffix)]
        if k.isdigit():
            found.append((int(k), p))
    return [case_log, *[p for _k, p in sorted(found)]]


def _shares(total: int, k: int) -> list[int]:
    """``total`` experts over ``k`` daemons, as even as can be."""
    return [total // k + (1 if i < total % k else 0) for i in range(k)]


def share_out(sequences: list, players: list[int], given=None) -> list[list]:
    """Sequences over daemons with ``players`` experts each: each, in order, to the daemon
    with the fewest problems for each of its experts (their order kept in each; ``given``:
    the problems each was given before, by earlier parts). Each daemon's experts then stand
    where its share was observed (``Engine`` places them)."""
    loads = [0.0] * len(players) if given is None else [float(n) for n in given]
    out: list[list] = [[] for _ in players]
    for seq in sequences:
        k = min(range(len(players)), key=lambda i: (loads[i] / players[i], i))
        out[k].append(seq)
        loads[k] += len(seq.problems)
    return out


class Engines:
    """The experts of ``settings`` over :func:`daemons_for` daemons (an :class:`Engine` each),
    presenting their shares of the sequences at once (a thread an engine); the interface of
    one :class:`Engine`."""

    def __init__(self, settings: ExpertSettings, case_log: Path, logdir: Path, out=None,
                 game_log: Path | None = None, compiled: bool = False) -> None:  # fmt: skip
        self.settings = settings
        k = daemons_for(settings)
        self.logdir = Path(logdir)
        if k == 1:
            self.engines = [Engine(settings, case_log, logdir, out, game_log, compiled)]
        else:
            self.engines = [
                Engine(
                    attrs.evolve(settings, players=n),
                    daemon_case_log(case_log, i),
                    self.logdir / f"daemon-{i}",
                    out,
                    None if game_log is None else Path(game_log) / f"daemon-{i}",
                    compiled,
                )
                for i, n in enumerate(_shares(settings.players, k), 1)
            ]

    def __enter__(self) -> Engines:
        entered = []
        try:
            for e in self.engines:
                entered.append(e.__enter__())
        except BaseException:
            for e in entered:
                e.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        for e in self.engines:
            with contextlib.suppress(Exception):
                e.__exit__(*exc)

    def status_all(self) -> dict:
        """Every daemon's feeds, one list."""
        return {"feeds": [f for e in self.engines for f in e.status_all()["feeds"]]}

    def present(self, paths, progress=None, retry_dir: Path | None = None) -> Presented:
        """Every sequence of ``paths`` (files, or :class:`~.engine.Parts` as they are made)
        presented whole, shared out among the daemons."""
        if len(self.engines) == 1:
            return self.engines[0].present(paths, progress, retry_dir)
        retry_dir = Path(retry_dir or self.logdir)
        retry_dir.mkdir(parents=True, exist_ok=True)
        players = [e.settings.players for e in self.engines]
        splitter = None
        if isinstance(paths, Parts):
            files = [Parts() for _ in self.engines]
            totals = [0] * len(self.engines)
            splitter = threading.Thread(
                target=_split_parts, args=(paths, files, players, retry_dir), name="parts", daemon=True
            )
            splitter.start()
        else:
            paths = [Path(paths)] if isinstance(paths, (str, Path)) else [Path(p) for p in paths]
            sequences = [s for p in paths for s in sequences_of(p)]
            shares = share_out(sequences, players)
            files = [_write_share(share, retry_dir / f"daemon-{i}") for i, share in enumerate(shares, 1)]
            totals = [sum(len(s.problems) for s in share) for share in shares]
        done = [0] * len(self.engines)
        lock = threading.Lock()
        results: list = [None] * len(self.engines)
        errors: list = []

        def report(i: int):
            def tell(n: int, total: int) -> None:
                with lock:
                    done[i], totals[i] = n, total
                    if progress is not None:
                        progress(sum(done), sum(totals))

            return tell

        def run(i: int) -> None:
            try:
                results[i] = self.engines[i].present(files[i], report(i), retry_dir / f"daemon-{i + 1}")
            except BaseException as exc:  # said once all are back; the others are stopped
                errors.append(exc)
                self.__exit__(None, None, None)

        threads = [
            threading.Thread(target=run, args=(i,), name=f"daemon-{i + 1}", daemon=True)
            for i in range(len(self.engines))
            if files[i] is not None
        ]  # (a daemon given parts waits for its first, or for the last part made)
        for t in threads:
            t.start()
        try:
            for t in threads:
                t.join()
        except BaseException:
            self.__exit__(None, None, None)
            for t in threads:
                t.join(timeout=30)
            raise
        if splitter is not None:
            splitter.join(timeout=30)
        if errors:
            raise errors[0]
        got = [r for r in results if r is not None]
        return Presented(
            sequences=sum(r.sequences for r in got),
            problems=sum(r.problems for r in got),
            seconds=max(r.seconds for r in got),
            restarts=sum(r.restarts for r in got),
            presented_again=sum(r.presented_again for r in got),
            unfinished=tuple(u for r in got for u in r.unfinished),
            cycles=sum(r.cycles for r in got),
            silenced=sum(r.silenced for r in got),
            moved=sum(r.moved for r in got),
        )


def _write_share(share: list, stem: Path) -> Path | None:
    """A daemon's share of sequences as a file of its own (compiled where they are), None
    for no share."""
    if not share:
        return None
    if all(isinstance(s.problems, CompiledProblems) for s in share):
        path = stem.with_name(stem.name + COMPILED_SUFFIX)
        write_compiled(path, share)
    else:
        path = stem.with_name(stem.name + ".jsonl")
        write_sequences(path, share)
    return path


def _split_parts(source: Parts, outs: list[Parts], players: list[int], folder: Path) -> None:
    """On a thread: each compiled file ``source`` gives, shared out among the daemons as it
    comes (:func:`share_out`, the problems given by the earlier parts counted), each
    daemon's share put to its own :class:`~.engine.Parts`; closed (or failed) with the
    source."""
    given = [0] * len(outs)
    k = 0
    try:
        while not source.done:
            for path in source.take(wait=1.0):
                k += 1
                shares = share_out(sequences_of(path), players, given)
                for i, share in enumerate(shares):
                    made = _write_share(share, folder / f"daemon-{i + 1}.part-{k}")
                    if made is not None:
                        outs[i].put(made)
                        given[i] += sum(len(s.problems) for s in share)
    except BaseException as exc:  # said by every daemon's presenter
        for out in outs:
            out.fail(exc)
        return
    for out in outs:
        out.close()
