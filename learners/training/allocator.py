"""Keep freed memory in the process: no page faults for the tensors of every step.

A training or evaluation step of the graph policies allocates and frees the same large
tensors (the MLP abstractor's (edges, batch) arrays are 2.6 MB at 128 views, 11 MB at
512) every time. glibc's allocator serves each from fresh pages (``mmap``, or a heap it
trimmed back to the system when the last one was freed), and the kernel zeroes and maps
those pages at first touch: at 512 views the paper's MLP policy took ~5,000 minor page
faults per forward and backward, at 2,048 ~97,000 (372 ms of system time a step).
``retain_freed_memory`` sets the allocator's thresholds so that freed blocks stay in the
process and are reused: on one thread, the graph encoder's forward and backward ran 1.4×
faster at 512 and 2,048 views, its no-gradient forward at 128 views 1.5× (MLP abstractor;
no abstraction 1.16× at 512; ``benchmarks/README.md``). The process then keeps its peak
heap for its lifetime.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 1 << 30
"""Blocks below this size (1 GiB) come from the heap, not from their own mapping."""
TRIM_THRESHOLD = 2**31 - 1
"""Free memory at the heap's top is returned to the system only beyond this (2 GiB)."""


def retain_freed_memory() -> bool:
    """Set glibc's ``mallopt`` thresholds (module docstring) for this process.

    Returns whether they were set: False where the C library is not glibc (macOS,
    Windows, musl), which then keeps its own policy.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
