"""Opening and saving case bases in either form: the Arrow store, or JSON lines.

:func:`load_casebase` opens a store (``.arrow``, ``.parquet``: told by the file's first
bytes, not its name) mapped, its cases made when asked; a JSON-lines case base is read and
checked, and its store written beside it (``CB.jsonl.arrow``, holding the JSON file's size and
modification time), so that the next opening maps that instead while the JSON file is
unchanged. :func:`save_casebase` writes by the name: ``.arrow``/``.feather`` an Arrow store,
``.parquet`` Parquet, anything else JSON lines.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from ..cases.case import CaseBase, read_casebase, write_casebase
from ..cases.textfiles import SequenceFileError
from .arrow import is_store, open_store, store_kind, stored_rows, write_store
from .schema import episode_meta, store_metadata

__all__ = ["load_casebase", "save_casebase", "cache_path"]


def cache_path(path: Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".arrow")


def _stamp(path: Path) -> list[int]:
    st = Path(path).stat()
    return [int(st.st_size), int(st.st_mtime_ns)]


def load_casebase(path: Path | str, cache: bool = True) -> CaseBase:
    """The case base at ``path``: a store opened mapped, or JSON lines (through the store
    cached beside it when ``cache``). Errors are :class:`SequenceFileError`, naming the file."""
    path = Path(path)
    if is_store(path):
        return open_store(path).casebase()
    if cache and path.is_file():
        cpath = cache_path(path)
        if cpath.is_file():
            try:
                store = open_store(cpath)
                if store.source_stamp == _stamp(path) and store.index_current:
                    return store.casebase()
            except SequenceFileError:
                pass  # a damaged or older cache: read the JSON lines and write it again
    cb = read_casebase(path)
    if cache:
        with contextlib.suppress(OSError):  # a read-only place: the JSON lines are enough
            write_store(cache_path(path), cb, stamp=_stamp(path))
            return open_store(cache_path(path)).casebase()
    return cb


def whole_store_table(cb: CaseBase):
    """The table of ``cb`` when it is every row of one store, in order (no case made); else None."""
    found = stored_rows(cb)
    if found is None:
        return None
    store, rows = found
    if len(cb.episodes) != len(store.episodes) or len(rows) != len(store) or not np.array_equal(rows, np.arange(len(store))):
        return None
    meta = []
    for e, stored in zip(cb.episodes, store.episodes, strict=True):
        meta.append(episode_meta(e, stored["start"]))
    return store.table().replace_schema_metadata(store_metadata(meta))


def save_casebase(path: Path | str, cb: CaseBase) -> None:
    """Write ``cb`` whole (or not at all) in the form the name says."""
    kind = store_kind(path)
    if kind is None:
        write_casebase(Path(path), cb)
        return
    table = whole_store_table(cb)
    write_store(path, cb if table is None else table)
