"""The daemon's case log: the records the core returns, written in order, and what happens
when the file does not take them (``docs/caselog.md``, When the disk fails).

:class:`CaseLogKeeper` takes the records of closed cycles and ended sequences as the core
returns them and writes them once the cycle's datagrams are out (:meth:`flush`). A write
that fails keeps them (the writer holds every line not written whole), says so once in the
log, and holds the daemon's clock (:attr:`held`) until :meth:`retry` writes them: no problem
is shown whose answer could not be kept, and no client is dropped.
"""

from __future__ import annotations

import math
import time

import structlog
import trio

from sequences.cases.caselog import CaseLogWriter

from ..core.results import RecordKind

__all__ = ["CaseLogKeeper"]

log = structlog.get_logger("fakeserver")

#: seconds between fsyncs of the case log while sequences end (each record is written to the
#: kernel as its cycle ends; the fsync is against the machine going down)
SYNC_EVERY_S = 1.0


class CaseLogKeeper:
    def __init__(self, writer: CaseLogWriter, core, retry_s: float = 1.0) -> None:
        self.writer = writer
        self.core = core  # the records' lines (its feeds retired as their ends are made)
        self.retry_s = retry_s
        self.held = False  # the file does not take records: the clock stands
        self.lost = 0  # records that could not be written by the end
        self.fault_at_close: str | None = None
        self._pending: list = []
        #: a sequence ended since the last fsync, and when that was: the file is fsync'ed
        #: on the writer's thread at most every SYNC_EVERY_S (each wake of that thread takes
        #: the interpreter lock from the loop: a campaign ends a sequence every few ms)
        self._unsynced = False
        self._synced = -math.inf

    def take(self, records) -> None:
        """Records to write at the next :meth:`flush`, in order."""
        if records:
            self._pending += records

    def flush(self) -> bool:
        """Write what was taken, flushed together as the cycle's batch (a sequence's end
        flushes everything before it; the file fsync'ed after it, on a thread of the
        writer's). True when this write failed and the clock is now held: the caller starts
        :meth:`retry`."""
        pending, self._pending = self._pending, []
        w = self.writer
        if self._unsynced and time.monotonic() - self._synced >= SYNC_EVERY_S and not self.held:
            self._unsynced = False
            self._synced = time.monotonic()
            w.sync(wait=False)  # fsync'ed off the loop's thread
        if not pending:
            return False
        for kind, line in self.core.record_lines(pending):
            w.write_line(line, kind)
            self._unsynced = self._unsynced or kind is RecordKind.SEQUENCE_END
        if w.flush() or self.held:  # handed to the kernel: a killed daemon loses none of it
            return False
        self.held = True
        log.error(
            "case log: presentation held",
            path=None if w.path is None else str(w.path),
            error=w.fault,
            waiting=w.waiting,
            cycle=self.core.view().cycle,
        )
        return True

    async def retry(self, released) -> None:
        """Try again every ``retry_s`` until the records are written; then the clock goes on
        (``released()`` wakes it)."""
        tries = 0
        while True:
            await trio.sleep(self.retry_s)
            tries += 1
            waiting = self.writer.waiting
            if self.writer.flush():
                self.writer.sync(wait=False)
                log.info(
                    "case log: writing again",
                    path=str(self.writer.path),
                    written=waiting,
                    tries=tries,
                    cycle=self.core.view().cycle,
                )
                self.held = False
                released()
                return

    def close(self) -> int:
        """The last records written, the file closed; what could not be written is counted
        (:attr:`lost`) and logged, never reported as written."""
        self.flush()
        self.fault_at_close = self.writer.fault
        self.lost = self.writer.close()
        if self.lost:
            log.error(
                "case log: records not written",
                path=str(self.writer.path),
                records=self.lost,
                error=self.fault_at_close,
            )
        return self.lost
