"""Freed memory kept in the process while a lifted IPOPT solve runs (glibc's ``mallopt``).

IPOPT's MUMPS allocates its factorization workspace on every factorization and frees it after.
glibc maps a block above its mmap threshold (at most 32 MiB) from the kernel and unmaps it when it
is freed, so at N = 10 and beyond every factorization faults its workspace's pages back in, and
the kernel zeroes them: system time, 15 % of a lifted solve at N = 10 and 19 % at N = 20
(docs/performance.md). :func:`retained_heap` has glibc serve large blocks from the heap and keep
what is freed while its block runs. Which memory a block comes from changes no number (the same
iterates bit for bit on the solves measured). Where the C library is not glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

# glibc's malloc.h: the parameters of mallopt
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
# glibc's documented defaults (mallopt(3)), set again when the outermost block ends
_DEFAULT_TRIM_THRESHOLD = 128 * 1024
_DEFAULT_MMAP_MAX = 65_536
# inside a block: no mmap'd blocks, and never give the heap's top back to the kernel
_RETAINED_TRIM_THRESHOLD = 2**31 - 1
_RETAINED_MMAP_MAX = 0


def _glibc() -> ctypes.CDLL | None:
    """The process's glibc, or None (another platform or C library)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.gnu_get_libc_version  # noqa: B018 - only glibc has it
        libc.mallopt  # noqa: B018
        libc.malloc_trim  # noqa: B018
    except (OSError, AttributeError):
        return None
    return libc


_LIBC = _glibc()
_LOCK = threading.Lock()
_depth = 0


def heap_is_managed() -> bool:
    """Whether :func:`retained_heap` acts here (glibc)."""
    return _LIBC is not None


@contextmanager
def retained_heap(enabled: bool = True) -> Iterator[None]:
    """Within the block, large allocations come from the heap and freed memory stays in the process.

    Nested blocks act as one; when the outermost ends, glibc's default thresholds are set again
    (which, as any ``mallopt`` call does, ends glibc's dynamic adjustment of its mmap threshold for
    the process) and ``malloc_trim`` gives the free memory back to the kernel. ``enabled=False``
    or a C library other than glibc: the block runs as it is."""
    global _depth
    if not enabled or _LIBC is None:
        yield
        return
    with _LOCK:
        if _depth == 0:
            _LIBC.mallopt(_M_MMAP_MAX, _RETAINED_MMAP_MAX)
            _LIBC.mallopt(_M_TRIM_THRESHOLD, _RETAINED_TRIM_THRESHOLD)
        _depth += 1
    try:
        yield
    finally:
        with _LOCK:
            _depth -= 1
            if _depth == 0:
                _LIBC.mallopt(_M_MMAP_MAX, _DEFAULT_MMAP_MAX)
                _LIBC.mallopt(_M_TRIM_THRESHOLD, _DEFAULT_TRIM_THRESHOLD)
                _LIBC.malloc_trim(0)
