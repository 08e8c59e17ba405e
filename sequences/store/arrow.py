"""Case bases as Arrow files: written once, memory-mapped when opened, appended in parts.

A store is an Arrow IPC file (``CB.arrow``, the format pyarrow, polars and DuckDB read;
``.parquet`` for exchange) with the columns of :mod:`sequences.store.schema` and, in its
schema's metadata, the format and its versions, the episodes (id, team, side, unum, the
protocol version, the source, the game setup, the rows they hold) and, for a store that
caches a JSON-lines case base, that file's size and modification time.

Opening maps the file: nothing is read until asked for, and a case is made only when one is
asked for (:class:`StoredCases`, the cases of an episode as a sequence). Cases appended later
(a round of the active loop adds its answers) go to ``CB.arrow.parts/`` as files of the same
layout, one an append, so the store is never written again whole; opening reads them after
the main file, and ``fakeserver casebase convert`` makes one file of all of it. A file of
another format, of another version, cut short or not Arrow at all is refused in one line
(:class:`sequences.cases.textfiles.SequenceFileError`).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path

import attrs
import numpy as np
import pyarrow as pa

from ..cases.case import CaseBase, Episode
from ..cases.storage import atomic_output
from ..cases.textfiles import SequenceFileError
from .rows import cases_from_table
from .schema import (
    INDEX_VERSION,
    SCHEMA,
    STORE_FORMAT,
    STORE_VERSION,
    casebase_table,
)

__all__ = [
    "CaseStore",
    "StoredCases",
    "Segment",
    "open_store",
    "write_store",
    "append_store",
    "is_store",
    "parts_dir",
    "part_files",
    "drop_parts",
    "store_kind",
    "stored_rows",
]

_ARROW_MAGIC = b"ARROW1"
_PARQUET_MAGIC = b"PAR1"
_BLOCK = 8  # cases made at once when one is asked for (a search's match: few rows)
_RUN = 256  # cases made at once when an episode is gone through in order
_KEEP_BLOCKS = 16384  # blocks kept made


def is_store(path: Path | str) -> str | None:
    """``"arrow"`` or ``"parquet"`` when the file is one, by its first bytes; else None."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(6)
    except OSError:
        return None
    if head == _ARROW_MAGIC:
        return "arrow"
    if head[:4] == _PARQUET_MAGIC:
        return "parquet"
    return None


def store_kind(path: Path | str) -> str | None:
    """What a case base of this name is written as: ``arrow`` (``.arrow``, ``.feather``),
    ``parquet`` (``.parquet``), or None (JSON lines)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".parquet":
        return "parquet"
    if suffix in (".arrow", ".feather"):
        return "arrow"
    return None


def parts_dir(path: Path | str) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".parts")


def part_files(path: Path | str) -> list[Path]:
    """The parts appended to the store at ``path``, in order."""
    parts = parts_dir(path)
    if not parts.is_dir():
        return []
    return sorted(p for p in parts.iterdir() if re.fullmatch(r"part-\d{6}\.arrow", p.name))


def drop_parts(path: Path | str, keep: int) -> None:
    """Remove the parts after the first ``keep`` (a round redone appends its part again)."""
    for p in part_files(path)[keep:]:
        p.unlink()


def _fail(path, message: str):
    raise SequenceFileError(str(path), 0, "file", message)


def write_store(path: Path | str, cb: CaseBase | pa.Table, *, stamp=None, files=None) -> Path:
    """Write ``cb`` (a case base, or a table with the store's metadata) as one store file:
    Parquet when :func:`store_kind` says so, else Arrow IPC. Whole or not at all; parts of
    an earlier store of that name are removed once the new file is in place."""
    path = Path(path)
    table = cb if isinstance(cb, pa.Table) else casebase_table(cb, stamp=stamp)
    with atomic_output(path, "wb", files=files) as fh:
        if store_kind(path) == "parquet":
            import pyarrow.parquet as pq

            pq.write_table(table, fh, compression="zstd")
        else:
            with pa.ipc.new_file(fh, table.schema) as w:
                w.write_table(table)  # a record batch a chunk (at most 2**31 objects each)
    parts = parts_dir(path)
    if parts.is_dir():
        for p in parts.glob("*.arrow"):
            p.unlink()
        parts.rmdir()
    return path


def append_store(path: Path | str, episodes, *, files=None) -> Path:
    """Append ``episodes`` (new ones: their ids must be new to the store) to the Arrow store
    at ``path`` as one part file; the main file is not written."""
    path = Path(path)
    store = open_store(path)
    have = {e["id"] for e in store.episodes}
    for e in episodes:
        if e.id in have:
            _fail(path, f"episode {e.id!r} is in the store already: an append adds new episodes")
    parts = parts_dir(path)
    parts.mkdir(exist_ok=True)
    n = len(store.files)  # the main file is 0: the first part is 1
    return write_store(parts / f"part-{n:06d}.arrow", CaseBase(tuple(episodes)), files=files)


@attrs.frozen(eq=False)
class Segment:
    """One record batch of a store's file (mapped), and where its rows are in the store."""

    path: Path
    batch: pa.RecordBatch
    row0: int  # the store's row of its first row


def _read_file(path: Path) -> tuple[list[pa.RecordBatch], dict]:
    """A store file's record batches (mapped, for Arrow) and its metadata, checked."""
    kind = is_store(path)
    try:
        if kind == "arrow":
            reader = pa.ipc.open_file(pa.memory_map(str(path), "r"))
            schema = reader.schema
            batches = [reader.get_batch(i) for i in range(reader.num_record_batches)]
        elif kind == "parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path, memory_map=True)
            schema = table.schema
            batches = table.combine_chunks().to_batches()
        else:
            _fail(path, "not a case-base store (neither Arrow nor Parquet)")
    except (pa.ArrowInvalid, pa.ArrowIOError, OSError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        _fail(path, f"cannot be read as an Arrow store (cut short or damaged?): {first[:120]}")
    raw = (schema.metadata or {}).get(b"rcss-fakeserver")
    if raw is None:
        _fail(path, "an Arrow file without the case-base metadata: not a case-base store")
    meta = json.loads(raw)
    if meta.get("format") != STORE_FORMAT:
        _fail(path, f"format {meta.get('format')!r}, expected {STORE_FORMAT}")
    if meta.get("format_version") != STORE_VERSION:
        _fail(path, f"format version {meta.get('format_version')}; this reader knows {STORE_VERSION}")
    if not schema.remove_metadata().equals(SCHEMA):
        _fail(path, "its columns are not the case-base store's (written by another version?)")
    cases = sum(e["cases"] for e in meta["episodes"])
    rows = sum(b.num_rows for b in batches)
    if cases != rows:
        _fail(path, f"its episodes say {cases} cases, it holds {rows} rows")
    return [b for b in batches if b.num_rows], meta


class CaseStore:
    """An opened store: its segments, its episodes (with their global rows) and lazy cases."""

    def __init__(self, path: Path | str, parts: int | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            _fail(self.path, "no such file" if not self.path.exists() else "not a file")
        files = [self.path] + part_files(self.path)
        if parts is not None:
            if parts > len(files) - 1:
                _fail(self.path, f"has {len(files) - 1} appended parts, not {parts}")
            files = files[: 1 + parts]
        self.segments: list[Segment] = []
        self.episodes: list[dict] = []
        self.files: list[Path] = files
        row = 0
        metas = []
        for f in files:
            batches, meta = _read_file(f)
            metas.append(meta)
            games = meta.get("games", [])
            for e in meta["episodes"]:
                e = dict(e)
                e["game"] = None if e["game"] is None else games[e["game"]]
                e["start"] += row
                self.episodes.append(e)
            for b in batches:
                self.segments.append(Segment(f, b, row))
                row += b.num_rows
        self.rows = row
        self.starts = np.array([s.row0 for s in self.segments] + [row], dtype=np.int64)
        self.index_current = all(m.get("index_version") == INDEX_VERSION for m in metas)
        self.source_stamp = metas[0].get("source_stamp")
        self._made: dict[tuple[int, int], list] = {}

    def __len__(self) -> int:
        return self.rows

    def column(self, name: str, lo: int = 0, hi: int | None = None) -> pa.ChunkedArray:
        """A column over rows ``lo:hi`` (across segments), mapped, not copied."""
        hi = self.rows if hi is None else hi
        chunks = []
        for s in self.segments:
            a, b = max(lo, s.row0), min(hi, s.row0 + s.batch.num_rows)
            if a < b:
                chunks.append(s.batch.column(name).slice(a - s.row0, b - a))
        return pa.chunked_array(chunks, type=SCHEMA.field(name).type)

    def table(self, columns=None) -> pa.Table:
        """The store as one table (the chosen columns), for a query tool (DuckDB, polars)."""
        cols = list(columns) if columns is not None else SCHEMA.names
        return pa.Table.from_batches([s.batch.select(cols) for s in self.segments])

    def segment_of(self, row: int) -> Segment:
        k = int(np.searchsorted(self.starts, row, side="right")) - 1
        return self.segments[k]

    def case(self, row: int):
        """The case of one row (made with its block of :data:`_BLOCK`, kept for a while)."""
        if not 0 <= row < self.rows:
            raise IndexError(row)
        seg = self.segment_of(row)
        local = row - seg.row0
        key = (seg.row0, local // _BLOCK)
        block = self._made.get(key)
        if block is None:
            lo = key[1] * _BLOCK
            block = cases_from_table(seg.batch.slice(lo, _BLOCK))
            if len(self._made) >= _KEEP_BLOCKS:
                self._made.pop(next(iter(self._made)))
            self._made[key] = block
        return block[local % _BLOCK]

    def casebase(self) -> CaseBase:
        """The store as a :class:`CaseBase` whose episodes make their cases when asked."""
        return CaseBase(
            tuple(
                Episode(
                    e["id"],
                    StoredCases(self, e["start"], e["start"] + e["cases"]),
                    e["team"],
                    e["side"],
                    e["unum"],
                    e["version"],
                    e["source"],
                    e["game"],
                )
                for e in self.episodes
            )
        )


class StoredCases(Sequence):
    """Rows ``lo:hi`` of a store as a sequence of cases; a slice is another view."""

    __slots__ = ("store", "lo", "hi")

    def __init__(self, store: CaseStore, lo: int, hi: int) -> None:
        self.store, self.lo, self.hi = store, lo, hi

    def __len__(self) -> int:
        return self.hi - self.lo

    def __getitem__(self, i):
        if isinstance(i, slice):
            a, b, step = i.indices(len(self))
            if step != 1:
                return tuple(self[k] for k in range(a, b, step))
            return StoredCases(self.store, self.lo + a, self.lo + max(a, b))
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        return self.store.case(self.lo + i)

    def __iter__(self):

        for lo in range(self.lo, self.hi, _RUN):
            hi = min(self.hi, lo + _RUN)
            while lo < hi:  # a run may cross from one record batch into the next
                seg = self.store.segment_of(lo)
                end = min(hi, seg.row0 + seg.batch.num_rows)
                yield from cases_from_table(seg.batch.slice(lo - seg.row0, end - lo))
                lo = end

    def __eq__(self, other) -> bool:
        if isinstance(other, StoredCases) and other.store is self.store:
            return (other.lo, other.hi) == (self.lo, self.hi)
        if isinstance(other, (tuple, list, StoredCases)):
            return len(other) == len(self) and all(a == b for a, b in zip(self, other, strict=True))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __add__(self, other) -> tuple:
        return tuple(self) + tuple(other)

    def __radd__(self, other) -> tuple:
        return tuple(other) + tuple(self)

    def __repr__(self) -> str:
        return f"StoredCases({self.store.path.name}, rows {self.lo}:{self.hi})"

    def column(self, name: str) -> pa.ChunkedArray:
        return self.store.column(name, self.lo, self.hi)


def open_store(path: Path | str, parts: int | None = None) -> CaseStore:
    """The store at ``path`` with its appended parts (only the first ``parts`` of them, when
    given: the case base as it was after that many appends)."""
    return CaseStore(path, parts)


def stored_rows(cb: CaseBase) -> tuple[CaseStore, np.ndarray] | None:
    """The store and the store rows of ``cb``'s cases in order, when every episode of ``cb``
    is a view of one store (opened, or split from one); else None."""
    store = None
    ranges = []
    for e in cb.episodes:
        c = e.cases
        if not isinstance(c, StoredCases) or (store is not None and c.store is not store):
            if len(c) == 0:
                continue
            return None
        store = c.store
        ranges.append((c.lo, c.hi))
    if store is None:
        return None
    rows = np.concatenate([np.arange(a, b, dtype=np.int64) for a, b in ranges]) if ranges else np.zeros(0, np.int64)
    return store, rows

