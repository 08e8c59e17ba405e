"""Keeping freed memory in the process: glibc's ``mallopt`` for fakeserver's commands.

numpy's temporaries of a few hundred kilobytes to a few megabytes (a batch of connections,
a case base's scores) are, by glibc's defaults, mapped fresh from the kernel and handed
back when freed, and every 4 KiB page of fresh memory costs a page fault when first
touched: on a virtual machine here that was a third of :func:`sequences.connecting.connectors.connect_many`'s
time. :func:`keep_freed_memory` raises the size from which glibc maps memory apart (32 MiB,
glibc's own upper bound for its adaptive threshold) and from which it returns the heap's
free top to the kernel (128 MiB), so that freed memory is reused. The price is that a
process keeps up to that much freed memory.

It changes the whole process, so the library does not call it: ``fakeserver``'s command
line does, at start, and the benchmarks that time library calls say whether they did.
Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["keep_freed_memory"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def keep_freed_memory(mmap_threshold: int = 32 << 20, trim_threshold: int = 128 << 20) -> bool:
    """Tell glibc to keep freed memory for reuse; True if it took the settings."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, mmap_threshold)) and bool(
        mallopt(_M_TRIM_THRESHOLD, trim_threshold)
    )
