"""``serve --game-log DIR``: game logs (``.rcg``) written as the case log grows, by a process
of their own (:mod:`fakeserver.core.gamelog` for the text).

Placing a problem on the field and writing its show costs a few hundred microseconds a
record, ten times what the whole case record costs the loop: so the loop does not do it. A
worker process follows the case log file (the daemon flushes it every cycle), and writes one
``.rcg`` an expert into DIR, flushed after each batch, so that a monitor can open a game log
while a campaign runs. The daemon tells it, over its stdin, first the parameter lines the
header carries (those its monitors get), then each sequence's observed team as the sequence
starts (which team in the problems' sees is the expert's own); closing its stdin
asks it to read the case log to its end, write the rest and exit. The worker exits as well
when the daemon is gone. It runs at the lowest priority (nice 19): it takes the processor
time the daemon and the experts leave, and catches up when they wait. What it costs the
cycle: one short line a sequence on a pipe (``bench/gamelog.py`` measures both sides).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import structlog

from sequences.cases.caselog import CaseRecord, parse_caselog_line

from ..core.gamelog import GameLog, expert_file

__all__ = ["GameLogFollower", "Teams", "follow"]

log = structlog.get_logger("fakeserver")


class GameLogFollower:
    """The daemon's side: the worker process, and the sequences' teams sent to it."""

    def __init__(self, case_log: Path, out_dir: Path, params, version: int = 6) -> None:
        self.case_log, self.out_dir = Path(case_log), Path(out_dir)
        self.params, self.version = params, version  # the header's texts (monitor_params)
        self._proc: subprocess.Popen | None = None
        self._pending = b""

    def start(self) -> None:
        """Start the worker, from the case log's end as it is now (what an earlier run left
        in it is not this run's)."""
        self.out_dir.mkdir(parents=True, exist_ok=True)
        offset = self.case_log.stat().st_size if self.case_log.exists() else 0
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "fakeserver.daemon.gamelogs", str(self.case_log),
             str(self.out_dir), "--version", str(self.version), "--parent", str(os.getpid()),
             "--offset", str(offset)],
            stdin=subprocess.PIPE,
        )  # fmt: skip
        server, player, types = self.params  # the first line: what the header carries
        self._proc.stdin.write((json.dumps({"params": [server, player, list(types)]}) + "\n").encode())
        self._proc.stdin.flush()
        os.set_blocking(self._proc.stdin.fileno(), False)
        log.info("game logs", folder=str(self.out_dir), version=self.version)

    def sequence(self, seq_id: str, team: str | None) -> None:
        """A sequence starts: its observer's team, for the worker (never blocks the loop:
        what the pipe does not take now goes with the next line)."""
        if self._proc is None or self._proc.stdin is None:
            return
        self._pending += (json.dumps({"sequence": seq_id, "team": team}) + "\n").encode()
        try:
            n = os.write(self._proc.stdin.fileno(), self._pending)
            self._pending = self._pending[n:]
        except BlockingIOError:
            pass
        except OSError:  # the worker is gone: the game logs stop, the daemon goes on
            self._pending = b""

    def close(self, timeout: float = 30.0) -> None:
        """Ask the worker to finish the case log and wait for it (killed after ``timeout``)."""
        if self._proc is None:
            return
        try:
            os.set_blocking(self._proc.stdin.fileno(), True)
            if self._pending:
                self._proc.stdin.write(self._pending)
            self._proc.stdin.close()
        except OSError:
            pass
        try:
            code = self._proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
            log.error("game logs: the worker did not finish in time", timeout=timeout)
        else:
            if code != 0:
                log.error("game logs: the worker failed", exit_code=code, folder=str(self.out_dir))
        self._proc = None


# -- the worker --------------------------------------------------------------------------


class Teams:
    """Sequence id -> team, read from ``stream`` (the worker's stdin) on a thread; ``done``
    once it is closed."""

    def __init__(self, stream=None) -> None:
        self.teams: dict[str, str | None] = {}
        self.done = threading.Event()
        self._stream = sys.stdin if stream is None else stream
        threading.Thread(target=self._read, daemon=True).start()

    def team_of(self, seq_id: str, wait: float = 1.0) -> str | None:
        """The observed team of a sequence. The daemon sends it as the sequence starts,
        before any of its cases is in the case log; should the line still be on its way
        (its thread not yet run), wait for it a little."""
        deadline = time.monotonic() + wait
        while seq_id not in self.teams and not self.done.is_set() and time.monotonic() < deadline:
            time.sleep(0.005)
        return self.teams.get(seq_id)

    def _read(self) -> None:
        for line in self._stream:
            try:
                obj = json.loads(line)
                self.teams[obj["sequence"]] = obj.get("team")
            except (ValueError, KeyError, TypeError):
                continue
        self.done.set()


def follow(case_log: Path, out_dir: Path, params, version: int, teams: Teams, parent: int,
           offset: int = 0, poll: float = 0.1) -> int:  # fmt: skip
    """Follow ``case_log`` from byte ``offset`` until ``teams.done`` (then to its end); the
    records written."""
    logs, files = {}, {}
    tail, lineno, written = b"", 0, 0
    while not case_log.exists() and not teams.done.is_set():
        time.sleep(poll)
    with open(case_log, "rb") as fh:
        fh.seek(offset)
        while True:
            finishing = teams.done.is_set() or os.getppid() != parent
            chunk = fh.read(1 << 20)
            if not chunk:
                if finishing:
                    break
                time.sleep(poll)
                continue
            lines = (tail + chunk).split(b"\n")
            tail = lines.pop()
            batch: dict = {}
            for raw in lines:
                lineno += 1
                try:
                    rec = parse_caselog_line(raw.decode("utf-8"), str(case_log), lineno)
                except (ValueError, UnicodeDecodeError):
                    continue  # the case log's own readers name it; the game log leaves it out
                if isinstance(rec, CaseRecord):
                    c = rec.client
                    key = (c.team, c.side, c.unum, c.seat)
                    batch.setdefault(key, []).append(rec)
            for key, recs in batch.items():
                if key not in logs:
                    logs[key] = GameLog(key[0], key[1] or "l", key[2], params, version=version)
                    files[key] = open(out_dir / expert_file(*key), "w", encoding="utf-8")  # noqa: SIM115
                    files[key].write(logs[key].header())
                files[key].write(logs[key].records(recs, teams.team_of))
                files[key].flush()
                written += len(recs)
    for f in files.values():
        f.close()
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fakeserver.daemon.gamelogs")
    ap.add_argument("case_log")
    ap.add_argument("out_dir")
    ap.add_argument("--version", type=int, default=6)
    ap.add_argument("--parent", type=int, default=os.getppid())
    ap.add_argument("--offset", type=int, default=0, help="where in the case log to begin")
    args = ap.parse_args(argv)
    with contextlib.suppress(OSError):  # idle time first: the daemon and experts keep theirs
        os.nice(19)
    line = sys.stdin.readline()  # the header's texts, as the daemon's monitors get them
    if not line:
        return 0  # the daemon went before it said them: nothing to write
    server, player, types = json.loads(line)["params"]
    params = (server, player, tuple(types))
    follow(Path(args.case_log), Path(args.out_dir), params, args.version, Teams(), args.parent,
           args.offset)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
