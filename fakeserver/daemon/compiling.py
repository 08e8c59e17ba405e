"""Sequences fed to the daemon, read, checked and compiled for the wire in worker processes
(:mod:`fakeserver.core.compiled`): the JSON decode and the build of every problem happen
outside the clock's process, so that feeding 150,000 problems does not take the loop's
interpreter lock from its cycles. What comes back is a few large buffers a sequence, which
cost the loop a memory copy to take in.

``--compile-workers 0`` reads and compiles on a thread of the daemon's own process instead
(the same result, under the loop's interpreter lock).
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os

import trio

from sequences.problem import Sequence
from sequences.textfiles import SequenceFileError, read_file_text

from ..core.compiled import compile_text

__all__ = ["Compiler", "compile_job"]


def compile_job(path: str | None, text: str | None, source: str, versions) -> tuple:
    """In a worker: ``("ok", sequences)`` or ``("error", message)`` (the error's own text:
    exceptions with their own arguments do not cross a process boundary whole)."""
    try:
        if text is None:
            text = read_file_text(path)
        return "ok", compile_text(text, source, versions)
    except (SequenceFileError, ValueError) as exc:
        return "error", str(exc)


def _warm() -> bool:
    return True


def _watch_parent(parent: int) -> None:
    """In a worker: exit when the daemon that started it is gone (killed with SIGKILL, say,
    it closes no pipe a blocked worker would notice)."""
    import os
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


class Compiler:
    """Worker processes (spawned, so that the daemon's threads and sockets stay its own)
    that read and compile what is fed."""

    def __init__(self, workers: int = 1) -> None:
        self.workers = workers
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None

    def start(self) -> None:
        """Start the workers now (the daemon does as it starts listening): a first feed
        does not wait for them."""
        if self.workers > 0 and self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_watch_parent,
                initargs=(os.getpid(),),
            )
            self._pool.submit(_warm)

    async def read(self, *, path: str | None = None, text: str | None = None, source: str, versions) -> list[Sequence]:
        """A file (``path``) or a text's sequences, compiled for ``versions``; raises
        ValueError with the reader's message (``file:line: field: ...``)."""
        versions = frozenset(versions)
        self.start()
        if self._pool is None:
            result = await trio.to_thread.run_sync(compile_job, path, text, source, versions)
        else:
            try:
                future = self._pool.submit(compile_job, path, text, source, versions)
                result = await trio.to_thread.run_sync(future.result)
            except concurrent.futures.process.BrokenProcessPool:
                # a worker was killed (out of memory, say): this feed fails, the next one
                # gets new workers
                self.close()
                raise ValueError(
                    f"{source}: the compiling worker process died; feed it again"
                ) from None
        status, value = result
        if status == "error":
            raise ValueError(value)
        return value

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
