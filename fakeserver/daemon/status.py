"""The daemon's status, made in one place: what ``fakeserver status`` and the control
socket's ``status`` answer (``docs/control.md``), and the cycle timing behind it."""

from __future__ import annotations

import collections
import math

import attrs
import numpy as np
import trio

__all__ = ["CycleTiming", "status_of"]


@attrs.define
class CycleTiming:
    """How late each of the last cycles started, and when its sends were done (ms after
    the boundary)."""

    samples: collections.deque = attrs.Factory(lambda: collections.deque(maxlen=1000))

    def add(self, late_ms: float, sent_ms: float) -> None:
        self.samples.append((late_ms, sent_ms))

    def summary(self) -> dict | None:
        """Median and p99 of both (nearest-rank quantiles of the last 1000 cycles)."""
        if not self.samples:
            return None
        arr = np.asarray(self.samples)
        q = np.quantile(arr, [0.5, 0.99], axis=0, method="lower")
        return {
            "cycles": len(arr),
            "start_late_median": round(float(q[0, 0]), 3),
            "start_late_p99": round(float(q[1, 0]), 3),
            "sent_median": round(float(q[0, 1]), 3),
            "sent_p99": round(float(q[1, 1]), 3),
        }


def _caselog_status(server) -> dict:
    """The case log's state; ``message`` is the one line a person reads
    (``case log: no space left on device, 12 records waiting``)."""
    w = server.records.writer
    fault, waiting = w.fault, w.waiting
    if w.path is None:
        message = "case log: none (records counted only)"
    elif fault is not None:
        message = f"case log: {fault}, {waiting} records waiting"
    else:
        message = f"case log: {w.path}, written"
    return {
        "path": None if w.path is None else str(w.path),
        "fault": fault,
        "waiting": waiting,
        "records": w.records,
        "message": message,
    }


def status_of(server, feeds: str = "all") -> dict:
    """The status of a running :class:`~fakeserver.daemon.daemon.FakeServer`; ``feeds``:
    ``all`` (a summary per feed) or ``counts`` (:func:`~fakeserver.core.feeding.feed_counts`).
    The core's part is :meth:`~fakeserver.core.servercore.ServerCore.status`; the rest is the
    daemon's own."""
    core = server.core.status(feeds)
    return {
        "ok": True,
        "port": server.port,
        "clock": server.config.clock,
        "cycle": core["cycle"],
        "time": core["time"],
        "paused": server.paused,
        "held": server.held,
        "presented": core["presented"],
        "timing_ms": server.timing.summary(),
        "cases": server.records.writer.cases,
        "case_log": _caselog_status(server),
        "clients": core["clients"],
        #: as observed: the observed places with feeds queued, and how many
        "places": core["places"],
        **({"feeds": core["feeds"]} if feeds == "all" else {"feed_counts": core["feed_counts"]}),
    }


async def wait_for_feeds(
    core, changed, sequence: str | None, timeout: float | None, summaries: bool = True
) -> dict:
    """Until the sequence (every feed with that id), or every feed, is done or incomplete;
    ``changed()`` is the event set when a feed next changes state; ``summaries``: the
    reply names each feed (a campaign's poll does without)."""

    if sequence is not None and not core.feed_summaries(sequence):
        return {"ok": False, "error": f"no sequence {sequence!r} was fed"}
    with trio.move_on_after(math.inf if timeout is None else timeout) as scope:
        while core.feeds_pending(sequence):
            await changed().wait()
    return {
        "ok": not scope.cancelled_caught,
        "timed_out": scope.cancelled_caught,
        **({"feeds": core.feed_summaries(sequence)} if summaries else {}),
        **({"error": "timed out"} if scope.cancelled_caught else {}),
    }
