"""Datagram framing: the NUL terminator, the receive buffer, and zlib compression.

* Every server message is one datagram ending in exactly one NUL (``std::ends``).
* After ``(compression N)`` with N in 1..9 every datagram, both ways, is its own zlib stream at
  level N, ended by a sync flush (``78 01 ... 00 00 ff ff`` at level 1); the NUL is inside.
* rcssserver receives into an 8192-byte buffer (``MaxMesg``): longer datagrams are cut there.
"""

from __future__ import annotations

import zlib

from .errors import MessageParseError

__all__ = ["MAX_MESSAGE", "frame", "unframe", "compress", "decompress"]

#: rcssserver's receive buffer size (param.h ``MaxMesg``).
MAX_MESSAGE = 8192


def compress(data: bytes, level: int) -> bytes:
    """One datagram as rcssserver compresses it: a fresh zlib stream at ``level``, sync-flushed."""
    c = zlib.compressobj(level)
    return c.compress(data) + c.flush(zlib.Z_SYNC_FLUSH)


def decompress(data: bytes) -> bytes:
    try:
        return zlib.decompressobj().decompress(data)
    except zlib.error as exc:
        raise MessageParseError(f"not a zlib datagram: {exc}") from None


def frame(text: str, compression: int = 0) -> bytes:
    """The datagram for one server message: text + NUL, compressed when ``compression`` > 0."""
    data = text.encode("latin-1") + b"\0"
    if compression > 0:
        return compress(data, compression)
    return data


def unframe(data: bytes, compressed: bool = False) -> str:
    """The message text of one server datagram (the client side's view): decompressed if need
    be, and cut at the first NUL."""
    if compressed or (len(data) >= 2 and data[0] == 0x78 and not data.endswith(b"\0")):
        data = decompress(data)
    nul = data.find(b"\0")
    if nul >= 0:
        data = data[:nul]
    return data.decode("latin-1")
