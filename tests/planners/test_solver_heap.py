"""The retained heap (:mod:`planners.solvers.heap`): inside the block a large block of memory comes
from the heap, not from a fresh mapping; nested blocks act as one; afterwards glibc maps large
blocks again. Read through glibc's own counters (``mallinfo2``: bytes in mapped blocks)."""

from __future__ import annotations

import ctypes
import sys

import pytest

from planners.solvers.heap import heap_is_managed, retained_heap

#: larger than glibc's largest mmap threshold (32 MiB), so that glibc maps it outside the block
LARGE = 64 * 1024 * 1024

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")


class _Mallinfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena",
            "ordblks",
            "smblks",
            "hblks",
            "hblkhd",
            "usmblks",
            "fsmblks",
            "uordblks",
            "fordblks",
            "keepcost",
        )
    ]


_LIBC = ctypes.CDLL("libc.so.6") if sys.platform.startswith("linux") else None
if _LIBC is not None:
    _LIBC.mallinfo2.restype = _Mallinfo2
    _LIBC.malloc.restype = ctypes.c_void_p
    _LIBC.malloc.argtypes = [ctypes.c_size_t]
    _LIBC.free.argtypes = [ctypes.c_void_p]


def mapped_by_a_large_malloc() -> int:
    """How many bytes of mapped blocks one malloc of ``LARGE`` bytes adds while it is held."""
    before = _LIBC.mallinfo2().hblkhd
    block = _LIBC.malloc(LARGE)
    assert block
    try:
        return _LIBC.mallinfo2().hblkhd - before
    finally:
        _LIBC.free(block)


def test_glibc_is_found():
    assert heap_is_managed()


def test_inside_the_block_a_large_malloc_maps_nothing_and_outside_it_does():
    assert mapped_by_a_large_malloc() >= LARGE
    with retained_heap():
        assert mapped_by_a_large_malloc() == 0
    assert mapped_by_a_large_malloc() >= LARGE


def test_nested_blocks_retain_until_the_outermost_ends():
    with retained_heap():
        with retained_heap():
            assert mapped_by_a_large_malloc() == 0
        assert mapped_by_a_large_malloc() == 0
    assert mapped_by_a_large_malloc() >= LARGE


def test_a_disabled_block_leaves_the_allocator_alone():
    with retained_heap(enabled=False):
        assert mapped_by_a_large_malloc() >= LARGE
