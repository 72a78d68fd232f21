"""Keeping freed memory for reuse in a process that segments frame after frame.

Segmenting a 640x480 frame allocates and frees a few dozen arrays of a few megabytes each. glibc's allocator hands
arrays that large straight back to the operating system (``mmap``/``munmap`` above its threshold, heap trimming
below it), so every frame touches fresh pages, and on a virtual machine a page fault is dear: on this project's
machine the same segmentation takes about 12 % less time when freed memory is kept (and twice as long when
every large array is mapped afresh). A long-running replay asks for this once; a one-shot command need not.
"""

from __future__ import annotations

import ctypes
import ctypes.util

__all__ = ["retain_freed_memory"]

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt parameters (malloc.h)
_MMAP_THRESHOLD_MAX = 32 << 20  # glibc's largest mmap threshold on 64-bit systems


def retain_freed_memory(keep: int = 512 << 20) -> bool:
    """Ask the C allocator to serve arrays up to 32 MB from its heap and to keep up to ``keep`` bytes of freed
    heap instead of returning them to the system.

    Affects the whole process (its peak memory is kept for reuse, not returned). Returns whether both settings
    applied: they do with glibc (Linux); elsewhere the call changes nothing.

    Raises
    ------
    ValueError
        ``keep`` is negative or does not fit a C int (2 GiB and more).
    """
    if not 0 <= keep < 2**31:
        raise ValueError(f"keep must be between 0 and 2**31 - 1 bytes; got {keep}")
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX)) and bool(mallopt(_M_TRIM_THRESHOLD, keep))
