"""Giving freed heap memory back to the operating system.

A learner allocates and frees many short-lived arrays of about 100 KB (observations on their way into the
compressed replay buffer, batches on their way out) between small long-lived ones (the compressed states). glibc's
allocator then keeps the freed space in its heap, so the resident size grows far past what is in use: filling a
buffer of 2000 transitions grew it by about 150 KB per transition where the compressed data is about 16 KB.
``malloc_trim`` returns that space; the trainer calls it every few hundred steps.

The opposite problem costs time: a batch-32 update allocates and frees activations of a few MB each (32 x 16 x 48
x 48 floats: 4.7 MB), above glibc's threshold for serving an allocation by its own ``mmap``. Each such allocation
then comes back from the kernel as fresh pages, zeroed on first touch: 7,363 page faults a portable ``smooth_ego``
update (``benchmarks.bench_campaign`` times what that costs a run). With ``keep_freed_memory`` allocations up to
32 MB come from the heap and freed space stays there for the next pass (0.1 faults an update); ``trim_heap`` still
returns it every few hundred steps. Neither changes a computed number.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import cache

# glibc's mallopt parameters (malloc.h) and the values set: the largest mmap threshold glibc accepts on 64-bit, and
# a trim threshold that leaves returning memory to trim_heap.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_BYTES = 32 * 2**20
TRIM_THRESHOLD_BYTES = 2**30


@cache
def _libc_function(name: str):
    library = ctypes.util.find_library("c")
    if library is None:
        return None
    try:
        return getattr(ctypes.CDLL(library), name)
    except (OSError, AttributeError):  # not glibc: nothing to do
        return None


def _malloc_trim():
    return _libc_function("malloc_trim")


def keep_freed_memory() -> bool:
    """Serve allocations up to 32 MB from glibc's heap and keep freed heap space for reuse (until ``trim_heap``):
    the update's activations stop costing fresh zeroed pages at every pass. ``False`` where the C library is not
    glibc or refuses the setting; the process is then left as it was."""
    mallopt = _libc_function("mallopt")
    if mallopt is None:
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mmap_set = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES))
    return mmap_set and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))


def trim_heap() -> bool:
    """Return free heap pages to the OS (glibc); ``False`` where the C library has no ``malloc_trim``."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
