"""Giving freed heap memory back to the operating system.

A learner allocates and frees many short-lived arrays of about 100 KB (observations on their way into the
compressed replay buffer, batches on their way out) between small long-lived ones (the compressed states). glibc's
allocator then keeps the freed space in its heap, so the resident size grows far past what is in use: filling a
buffer of 2000 transitions grew it by about 150 KB per transition where the compressed data is about 16 KB.
``malloc_trim`` returns that space; the trainer calls it every few hundred steps.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import cache


@cache
def _malloc_trim():
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        return ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):  # not glibc: nothing to do
        return None


def trim_heap() -> bool:
    """Return free heap pages to the OS (glibc); ``False`` where the C library has no ``malloc_trim``."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
