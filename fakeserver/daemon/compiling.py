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
import ctypes
import ctypes.util
import gc
import multiprocessing
import os

import trio

from sequences.cases.problem import Sequence
from sequences.cases.textfiles import SequenceFileError, read_file_bytes, read_file_text, utf8_text

from ..core.compiled import PartPlan, compile_part, compile_text, join_parts, plan_parts

__all__ = ["Compiler", "compile_job"]


def _job(work) -> tuple:
    """In a worker: ``("ok", what work() made)`` or ``("error", message)`` (the error's own
    text: exceptions with their own arguments do not cross a process boundary whole); then
    the memory the job freed handed back to the kernel (a worker that read a 3,858-problem
    file held twice its idle size until the next job otherwise)."""
    try:
        return "ok", work()
    except (SequenceFileError, ValueError) as exc:
        return "error", str(exc)
    finally:
        gc.collect()
        _TRIM()


def _text(path: str | None, text: str | None) -> str:
    return read_file_text(path) if text is None else text


def compile_job(path: str | None, text: str | None, source: str, versions) -> tuple:
    """In a worker: a file's (or a text's) sequences compiled."""
    return _job(lambda: compile_text(_text(path, text), source, versions))


def _bytes(path: str | None, text: str | None, start: int = 0, end: int | None = None) -> bytes:
    return read_file_bytes(path, start, end) if text is None else text.encode("utf-8")[start:end]


def plan_job(path: str | None, text: str | None, source: str, parts: int) -> tuple:
    """In a worker: where to cut a file (or a text) into ``parts`` parts and the versions
    its headers name (:func:`~fakeserver.core.compiled.plan_parts`)."""
    return _job(lambda: plan_parts(_bytes(path, text), source, parts))


def part_job(path: str | None, text: str | None, source: str, versions, plan: PartPlan) -> tuple:
    """In a worker: one part of a file compiled (a
    :class:`~fakeserver.core.compiled.CompiledPart`) from the file's bytes
    ``plan.start:plan.end`` alone (or the text's)."""

    def work():
        chunk = utf8_text(_bytes(path, text, plan.start, plan.end), source, plan.first_line)
        return compile_part(chunk, source, versions, plan)

    return _job(work)


def _malloc_trim():
    """glibc's ``malloc_trim(0)`` (free heap memory back to the kernel); elsewhere nothing."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return lambda: None
    trim.argtypes = [ctypes.c_size_t]
    return lambda: trim(0)


_TRIM = _malloc_trim()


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
        ValueError with the reader's message (``file:line: field: ...``). With more than one
        worker, a file of more than a few blocks of problems is cut into a part a worker
        (:func:`~fakeserver.core.compiled.plan_parts`), compiled at once, and joined."""
        versions = frozenset(versions)
        self.start()
        if self._pool is None:
            status, value = await trio.to_thread.run_sync(compile_job, path, text, source, versions)
        elif self.workers < 2:
            status, value = await self._run(source, compile_job, path, text, source, versions)
        else:
            status, value = await self._run(source, plan_job, path, text, source, self.workers)
            if status == "ok":
                plans, named = value
                if len(plans) == 1:
                    status, value = await self._run(source, compile_job, path, text, source, versions)
                else:
                    status, value = await self._parts(path, text, source, versions | named, plans)
        if status == "error":
            raise ValueError(value)
        return value

    async def _parts(self, path, text, source, versions, plans) -> tuple:
        """Every part compiled by the workers at once, then joined (the first error in the
        file's order, if any)."""
        futures = [self._submit(source, part_job, path, text, source, versions, p) for p in plans]
        results = []
        for future in futures:
            results.append(await self._wait(source, future))
        bad = next((v for s, v in results if s == "error"), None)
        if bad is not None:
            return "error", bad
        try:
            return "ok", join_parts([v for _s, v in results], plans, source)
        except SequenceFileError as exc:
            return "error", str(exc)

    async def _run(self, source: str, job, *args) -> tuple:
        return await self._wait(source, self._submit(source, job, *args))

    def _submit(self, source: str, job, *args):
        try:
            return self._pool.submit(job, *args)
        except concurrent.futures.process.BrokenProcessPool:
            self._died(source)

    async def _wait(self, source: str, future) -> tuple:
        try:
            return await trio.to_thread.run_sync(future.result)
        except concurrent.futures.process.BrokenProcessPool:
            self._died(source)

    def _died(self, source: str):
        """A worker was killed (out of memory, say): this feed fails, the next one gets new
        workers."""
        self.close()
        raise ValueError(f"{source}: the compiling worker process died; feed it again") from None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
