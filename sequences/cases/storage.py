"""Writing files so that a failure loses nothing, and the faults the tests inject.

Two ways to write, one rule (an answer acknowledged is an answer kept; a file is whole or it
is not there):

* **Outputs** (case bases, sequence and problems files, campaign state, reports, plots) are
  written with :func:`atomic_output`: to a temporary name beside the target, flushed and
  fsync'ed, then renamed over it. A failure at any point (no space, an I/O error, a
  read-only file system) leaves the previous file, or none, and raises
  :class:`OutputError`, which names the target and says what failed in one line.
* **Logs** that grow as the daemon runs (the case log) append whole lines through
  :class:`AppendLog`: lines are taken in at once and written when the file takes them; a
  write that fails keeps them in memory, cuts the file back to its last whole line and
  tries again later (:meth:`AppendLog.flush`).

Every write goes through a :class:`Files`, the file system as a writer sees it. The real one
is :class:`Files`; :class:`FaultyFiles` fails on demand (after N bytes, with ENOSPC, EIO,
EROFS...) so that CI runs the faults without special file systems. A test passes one in, or
sets the environment variable ``FAKESERVER_FAULTS`` for a whole process (a daemon or a
command started as a subprocess)::

    FAKESERVER_FAULTS="ENOSPC:after=20000:match=*.jsonl"

(the error's name, the bytes each matching file takes before it fails, a glob on the file's
name; several specs are separated by ``;``). The domain knows nothing of the wire; this
module knows only files.
"""

from __future__ import annotations

import contextlib
import errno as _errno
import fnmatch
import io
import math
import os
import secrets
import time
from collections.abc import Iterator
from pathlib import Path

import attrs

__all__ = [
    "FAULTS_ENV",
    "Files",
    "FaultyFiles",
    "FaultSpec",
    "OutputError",
    "AppendLog",
    "atomic_output",
    "write_output",
    "files_for",
    "parse_faults",
    "describe_error",
]

FAULTS_ENV = "FAKESERVER_FAULTS"


def describe_error(exc: OSError) -> str:
    """``no space left on device``: an OSError's text as a line says it."""
    text = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc))
    if text[1:2].isupper():  # a name such as AF_UNIX keeps its case
        return text
    return text[:1].lower() + text[1:]


class OutputError(OSError):
    """An output that could not be written; ``str()`` is the one line a command prints."""

    def __init__(self, path: Path | str, cause: OSError) -> None:
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))
        self.path = str(path)
        self.cause = cause

    def __str__(self) -> str:
        return f"cannot write {self.path}: {describe_error(self.cause)}"


class Files:
    """The file system as the writers see it: the real one."""

    def open(self, path: Path | str, flags: int, mode: int = 0o666) -> int:
        return os.open(path, flags, mode)

    def write(self, fd: int, data) -> int:
        return os.write(fd, data)

    def fsync(self, fd: int) -> None:
        os.fsync(fd)

    def truncate(self, fd: int, size: int) -> None:
        os.ftruncate(fd, size)

    def replace(self, src: Path | str, dst: Path | str) -> None:
        os.replace(src, dst)


@attrs.frozen
class FaultSpec:
    """One fault from ``FAKESERVER_FAULTS``: files whose name matches take ``after`` bytes,
    then every write fails with ``error``."""

    error: int
    after: int = 0
    match: str = "*"

    def applies(self, path: Path | str) -> bool:
        return fnmatch.fnmatch(Path(path).name, self.match)


def parse_faults(text: str) -> tuple[FaultSpec, ...]:
    """``ENOSPC:after=100:match=*.png;EIO`` -> specs; ValueError names the bad part."""
    specs = []
    for part in filter(None, (p.strip() for p in text.split(";"))):
        name, *fields = part.split(":")
        code = getattr(_errno, name.strip().upper(), None)
        if not isinstance(code, int):
            raise ValueError(f"{FAULTS_ENV}: {name!r} is no errno name (ENOSPC, EIO, EROFS...)")
        kw: dict = {}
        for f in fields:
            key, sep, value = f.partition("=")
            if key == "after" and sep and value.isdigit():
                kw["after"] = int(value)
            elif key == "match" and sep and value:
                kw["match"] = value
            else:
                raise ValueError(f"{FAULTS_ENV}: {f!r} (expected after=BYTES or match=GLOB)")
        specs.append(FaultSpec(code, **kw))
    return tuple(specs)


@attrs.define(slots=True)
class FaultyFiles(Files):
    """A file system that takes ``after`` bytes of writes and then fails every write (and
    fsync) with ``error`` until :meth:`heal`; a write that crosses the budget is cut short, as
    a real full disk cuts it. ``at_open``: opening a file fails too (a read-only file
    system)."""

    error: int = _errno.ENOSPC
    after: int = 0
    at_open: bool = False
    failing: bool = True
    written: int = 0
    failures: int = 0

    def _fail(self, path=None) -> OSError:
        self.failures += 1
        return OSError(self.error, os.strerror(self.error), *([str(path)] if path else []))

    def open(self, path, flags, mode=0o666) -> int:
        if self.failing and self.at_open and flags & (os.O_WRONLY | os.O_RDWR):
            raise self._fail(path)
        return os.open(path, flags, mode)

    def write(self, fd: int, data) -> int:
        if not self.failing:
            return os.write(fd, data)
        room = self.after - self.written
        if room <= 0:
            raise self._fail()
        n = os.write(fd, memoryview(data)[:room])
        self.written += n
        return n

    def fsync(self, fd: int) -> None:
        if self.failing and self.after - self.written <= 0:
            raise self._fail()
        os.fsync(fd)

    def heal(self) -> None:
        """Space is back: writes go through again."""
        self.failing = False

    def fail(self, error: int | None = None, after: int = 0) -> None:
        """Fail again, after ``after`` more bytes."""
        self.error = self.error if error is None else error
        self.failing, self.written, self.after = True, 0, after


def files_for(path: Path | str, files: Files | None = None) -> Files:
    """The file system a writer of ``path`` uses: ``files`` if given, else a faulty one where
    ``FAKESERVER_FAULTS`` names a fault for this file, else the real one. (Each call gives a
    new faulty one: its byte budget is the file's.)"""
    if files is not None:
        return files
    text = os.environ.get(FAULTS_ENV)
    if text:
        for spec in parse_faults(text):
            if spec.applies(path):
                return FaultyFiles(spec.error, spec.after)
    return Files()


class _Sink(io.RawIOBase):
    """A raw file over a descriptor whose writes go through a :class:`Files`."""

    def __init__(self, files: Files, fd: int) -> None:
        self._files, self._fd = files, fd

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:
        return self._files.write(self._fd, b)

    def fileno(self) -> int:
        return self._fd


def _write_all(files: Files, fd: int, data) -> int:
    """Write all of ``data``; on a failure the OSError carries ``written`` (bytes that went)."""
    view = memoryview(data)
    done = 0
    while done < len(view):
        try:
            n = files.write(fd, view[done:])
        except OSError as exc:
            exc.written = done  # type: ignore[attr-defined]
            raise
        if n <= 0:  # pragma: no cover - a write that takes nothing and says nothing
            exc = OSError(_errno.EIO, "the write took nothing")
            exc.written = done  # type: ignore[attr-defined]
            raise exc
        done += n
    return done


@contextlib.contextmanager
def atomic_output(
    path: Path | str, mode: str = "w", *, encoding: str = "utf-8", files: Files | None = None
) -> Iterator:
    """A file to write ``path`` through: text (``"w"``) or bytes (``"wb"``), written to a
    temporary name beside it and renamed over it once whole and on disk. On any failure the
    temporary file is removed, ``path`` keeps what it had (or stays absent) and
    :class:`OutputError` names ``path``."""
    path = Path(path)
    if mode not in ("w", "wb"):
        raise ValueError(f"mode {mode!r}: an output is written whole, 'w' or 'wb'")
    files = files_for(path, files)
    # pid and a random token: writers in separate containers sharing a volume are all pid 1
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
    try:
        if path.is_dir():
            raise IsADirectoryError(_errno.EISDIR, "is a directory", str(path))
        fd = files.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
    except OSError as exc:
        raise OutputError(path, exc) from None
    raw = _Sink(files, fd)
    buffered = io.BufferedWriter(raw, 1 << 16)
    fh = buffered if mode == "wb" else io.TextIOWrapper(buffered, encoding=encoding, newline="")
    ok = False
    try:
        try:
            yield fh
            fh.flush()
            files.fsync(fd)
        except OSError as exc:
            raise OutputError(path, exc) from None
        ok = True
    finally:
        with contextlib.suppress(OSError, ValueError):
            fh.close()  # flushes what is left when it can; the descriptor is closed anyway
        with contextlib.suppress(OSError):
            os.close(fd)
        if ok:
            try:
                files.replace(tmp, path)
            except OSError as exc:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
                raise OutputError(path, exc) from None
        else:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def write_output(path: Path | str, data: str | bytes, *, files: Files | None = None) -> None:
    """``path`` written whole with ``data`` (:func:`atomic_output`)."""
    with atomic_output(path, "wb" if isinstance(data, bytes) else "w", files=files) as fh:
        fh.write(data)


class AppendLog:
    """A log file that grows by whole lines and never loses one it has taken in.

    :meth:`append` takes a line (bytes, newline included) into memory; :meth:`flush` writes
    every line taken in and returns True when the file holds them all. A write that fails
    keeps the lines not written whole, cuts the file back to its last whole line (a partial
    write never leaves a broken line) and records the error in :attr:`fault`; the next
    :meth:`flush` tries again from there. A file removed under the log is made again at its
    path with everything written so far (the old inode is read back), then written on.
    """

    def __init__(
        self, path: Path | str, files: Files | None = None, header: bytes | None = None, recheck_s: float = 0.0
    ):
        self.path = Path(path)
        #: seconds between looks at whether the file was removed under the log (two system
        #: calls a look: a daemon flushing a thousand times a second looks twice a second)
        self.recheck_s = recheck_s
        self._looked = -math.inf
        self.files = files_for(self.path, files)
        self._fd = self.files.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o666)
        self.size = os.fstat(self._fd).st_size  # bytes on file, up to its last whole line
        self._pending: list[bytes] = []
        self.fault: OSError | None = None
        self.lines_written = 0
        if self.size == 0 and header is not None:
            self.append(header)
            self.flush()
        elif self.size:
            self._cut_to_last_line()

    @property
    def waiting(self) -> int:
        """Lines taken in and not yet on file."""
        return len(self._pending)

    def append(self, line: bytes) -> None:
        self._pending.append(line)

    def _cut_to_last_line(self) -> None:
        """A file left with a broken last line (a crash mid-write) is cut back to the line
        before it: appending after it would glue the next record to the broken one."""
        tail = os.pread(self._fd, 1, self.size - 1)
        if tail == b"\n":
            return
        start = max(0, self.size - (1 << 20))
        chunk = os.pread(self._fd, self.size - start, start)
        cut = chunk.rfind(b"\n")
        self.size = start + cut + 1 if cut >= 0 else start
        self.files.truncate(self._fd, self.size)

    def _reopen_if_removed(self, always: bool = False) -> None:
        """The file was removed (or replaced) under the log: make it again at its path with
        what the old one held, and write on there. Looked at every :attr:`recheck_s`
        seconds (and ``always`` on closing, and while a write fails): what was written to
        the removed file meanwhile is read back from it, so nothing is lost either way."""
        now = time.monotonic()
        if not always and self.fault is None and now - self._looked < self.recheck_s:
            return
        self._looked = now
        try:
            same = os.path.samestat(os.fstat(self._fd), os.stat(self.path))
        except FileNotFoundError:
            same = False
        if same:
            return
        fd = self.files.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_TRUNC, 0o666)
        try:
            offset = 0
            while offset < self.size:
                chunk = os.pread(self._fd, min(1 << 20, self.size - offset), offset)
                if not chunk:
                    break
                _write_all(self.files, fd, chunk)
                offset += len(chunk)
        except OSError:
            os.close(fd)
            raise
        os.close(self._fd)
        self._fd = fd

    def flush(self) -> bool:
        """Write every line taken in; True if the file now holds them all. On a failure the
        error is kept in :attr:`fault` (and nothing raised): the lines wait for the next
        call."""
        if self._fd is None:
            return not self._pending
        try:
            self._reopen_if_removed()
            if self.fault is not None:  # the last try may have left a piece of a line
                self.files.truncate(self._fd, self.size)
        except OSError as exc:
            self.fault = exc
            return False
        if not self._pending:
            self.fault = None
            return True
        data = b"".join(self._pending)
        try:
            _write_all(self.files, self._fd, data)
        except OSError as exc:
            written = getattr(exc, "written", 0)
            whole = 0  # lines written whole
            total = 0
            for line in self._pending:
                if total + len(line) > written:
                    break
                total += len(line)
                whole += 1
            del self._pending[:whole]
            self.size += total
            self.lines_written += whole
            with contextlib.suppress(OSError):
                self.files.truncate(self._fd, self.size)
            self.fault = exc
            return False
        self.size += len(data)
        self.lines_written += len(self._pending)
        self._pending.clear()
        self.fault = None
        return True

    def fsync(self) -> None:
        if self._fd is not None:
            self.files.fsync(self._fd)

    def fileno(self) -> int:
        return self._fd

    def close(self) -> int:
        """Flush, fsync and close; returns the lines that could not be written (lost)."""
        if self._fd is None:
            return len(self._pending)
        with contextlib.suppress(OSError):
            self._reopen_if_removed(always=True)
        self.flush()
        with contextlib.suppress(OSError):
            self.files.fsync(self._fd)
        os.close(self._fd)
        self._fd = None
        return len(self._pending)
