"""Giving the C heap's free pages back to the system, for processes that run for hours."""

from __future__ import annotations

import ctypes
import ctypes.util
from collections.abc import Callable


def _find_malloc_trim() -> Callable[[int], int] | None:
    try:
        fn = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
    return fn


_MALLOC_TRIM = _find_malloc_trim()


def release_free_heap() -> bool:
    """Give the C heap's free pages back to the system (glibc's `malloc_trim(0)`: every arena,
    not only the top); False where there is no glibc (nothing done).

    Without it the main arena grows by a megabyte now and then while the heap in use stays
    flat: fragmentation, not a leak (a 90-minute soak: RSS +4.6 MiB per simulated hour after
    20 minutes, the `[heap]` mapping +2.2 MiB in 19 minutes, C heap in use flat). A likely
    cause: the loop's transient map arrays (up to about 2 MiB each, every cycle) come from the
    heap once glibc's dynamic mmap threshold has risen above them.
    """
    if _MALLOC_TRIM is None:
        return False
    _MALLOC_TRIM(0)
    return True


__all__ = ["release_free_heap"]
