"""Reading the text files users give: gzip or not, whatever the name, and one
:class:`SequenceFileError` naming the file (and the line and field, where there is one) for
anything that cannot be read (missing, a folder, a gzip stream cut short, not UTF-8, not
JSON); and what a line of a JSON lines file is (:func:`line_kind`)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "SequenceFileError",
    "GZIP_MAGIC",
    "read_file_text",
    "read_json_file",
    "iter_file_lines",
    "line_kind",
    "is_header_line",
]


class SequenceFileError(ValueError):
    """A bad sequence file: ``str()`` is ``file:line: field: what is wrong``."""

    def __init__(self, path: str, line: int, field: str, message: str) -> None:
        super().__init__(f"{path}:{line}: {field}: {message}" if line else f"{path}: {message}")
        self.path, self.line, self.field, self.reason = path, line, field, message


GZIP_MAGIC = b"\x1f\x8b"


def _cannot_read(name: str, exc: OSError) -> SequenceFileError:
    if isinstance(exc, IsADirectoryError):
        return SequenceFileError(name, 0, "file", "is a directory, not a file")
    text = exc.strerror or str(exc)
    return SequenceFileError(name, 0, "file", f"cannot read: {text[:1].lower() + text[1:]}")


def read_file_text(path: Path | str) -> str:
    """A text file's content, gzip or not (by its first bytes, whatever its name): one
    :class:`SequenceFileError` for a file that is missing, a folder, a gzip stream cut short
    or not UTF-8 (naming the line)."""
    return utf8_text(read_file_bytes(path), str(path))


def read_file_bytes(path: Path | str, start: int = 0, end: int | None = None) -> bytes:
    """A file's bytes, ``start:end`` of them, unpacked first where it is gzip (by its first
    bytes); one :class:`SequenceFileError` for a file that is missing, a folder or a gzip
    stream cut short. A plain file's part is read alone (a worker compiling one part of a
    large file)."""
    name = str(path)
    try:
        with open(path, "rb") as fh:
            if fh.read(2) != GZIP_MAGIC:
                fh.seek(start)
                return fh.read() if end is None else fh.read(max(0, end - start))
            fh.seek(0)
            data = fh.read()
    except OSError as exc:
        raise _cannot_read(name, exc) from None
    if data[:2] == GZIP_MAGIC:
        import gzip
        import zlib

        try:
            data = gzip.decompress(data)
        except EOFError:
            raise SequenceFileError(name, 0, "file", "the gzip stream is cut short (a truncated file)") from None
        except (OSError, zlib.error) as exc:
            raise SequenceFileError(name, 0, "file", f"not a valid gzip file ({exc})") from None
    return data[start:end]


def utf8_text(data: bytes, name: str, first_line: int = 1) -> str:
    """Bytes of a text file (from its line ``first_line``) as text: one
    :class:`SequenceFileError` naming the line where they are not UTF-8."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + first_line
        raise SequenceFileError(
            name, line, "line", f"not UTF-8 text (byte 0x{data[exc.start]:02x}): a binary file?"
        ) from None


def read_json_file(path: Path | str):
    """A JSON file's value (a campaign's state, a report): :class:`SequenceFileError` naming
    the file and the line for one that is missing, cut short or not JSON."""
    text = read_file_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise SequenceFileError(
            str(path), exc.lineno, "json", f"not JSON: {exc.msg} at column {exc.colno} (a damaged file?)"
        ) from None


def iter_file_lines(path: Path | str) -> Iterator[tuple[int, str]]:
    """(line number, line) of a text file, gzip or not, read as it goes (a case log of
    100,000 records); the same errors as :func:`read_file_text`, raised where they are met."""
    import gzip
    import io

    name = str(path)
    try:
        raw = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise _cannot_read(name, exc) from None
    with raw:
        binary = gzip.GzipFile(fileobj=raw) if raw.peek(2)[:2] == GZIP_MAGIC else raw
        text = io.TextIOWrapper(binary, encoding="utf-8", newline=None)
        lineno = 0
        try:
            for lineno, line in enumerate(text, 1):  # noqa: B007 - read after the loop
                yield lineno, line
        except EOFError:
            raise SequenceFileError(
                name, 0, "file", f"the gzip stream is cut short after line {lineno} (a truncated file)"
            ) from None
        except UnicodeDecodeError:
            raise SequenceFileError(name, lineno + 1, "line", "not UTF-8 text: a binary file?") from None
        except OSError as exc:  # a gzip header that is no gzip's
            raise SequenceFileError(name, 0, "file", f"cannot read: {exc}") from None


_KIND_PREFIXES = ('{"kind":"', '{"kind": "')


def line_kind(line: str) -> str | None:
    """What a line of a sequence (or problems, or case log) file is: its top-level
    ``kind`` (``sequence``, ``problem``...), or None for a blank line or one that is not a
    JSON object. The one place that decides: a line whose first key is ``kind`` (as this
    package writes every line) is told by that key without parsing the rest (the first key
    after ``{`` is a top-level key whatever follows); any other line is parsed."""
    text = line.strip()
    if not text:
        return None
    for prefix in _KIND_PREFIXES:
        if text.startswith(prefix):
            end = text.find('"', len(prefix))
            value = text[len(prefix) : end]
            if end > 0 and "\\" not in value:
                return value
    try:
        obj = json.loads(text)
    except ValueError:
        return None
    kind = obj.get("kind") if isinstance(obj, dict) else None
    return kind if isinstance(kind, str) else None


def is_header_line(line: str) -> bool:
    """Is this line a sequence's header (:func:`line_kind`)?"""
    return line_kind(line) == "sequence"
