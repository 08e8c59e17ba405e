"""The case log: one JSON line per presented problem, appended as its cycle closes.

Every record is flushed at once, the file is fsync'ed at the end of every sequence, and the
file is only ever opened for appending, so a restart never truncates an existing log.

Record fields (``docs/caselog.md``): ``kind`` "case", ``sequence``, ``step``, ``role``,
``cycle`` (the wire cycle), ``time`` (the problem's original time), ``client`` (team, side,
unum, version), ``problem`` (as in the sequence file), ``commands`` (every command of the
cycle: raw datagram text and parsed form), ``action`` (the body action, or "none"),
``answer`` (the known answer, when the sequence had one). Sequence ends are logged as
``{"kind": "sequence_end", "sequence", "complete", "presented", ...}``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ["CaseLog"]


class CaseLog:
    def __init__(self, path: Path | None) -> None:
        self.path = Path(path) if path is not None else None
        self._fh = None
        self.records = 0
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.path.open("a", encoding="utf-8")

    def append(self, record: dict) -> None:
        self._write(json.dumps(record, separators=(",", ":")))

    def append_with(self, record: dict, key: str, json_text: str) -> None:
        """Append ``record`` with ``key`` set to already-serialised JSON (the problem, which
        is serialised once per sequence rather than once per presentation)."""
        head = json.dumps(record, separators=(",", ":"))
        self._write(f'{head[:-1]},"{key}":{json_text}}}')

    def _write(self, line: str) -> None:
        self.records += 1
        if self._fh is None:
            return
        self._fh.write(line + "\n")
        self._fh.flush()

    def sync(self) -> None:
        if self._fh is not None:
            self._fh.flush()
            os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            self.sync()
            self._fh.close()
            self._fh = None
