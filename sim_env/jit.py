"""The one way the env compiles its kernels: numba's ``njit`` with ``nogil``, cached on disk where a cache can live.

numba caches compiled code next to the source file (``__pycache__``) or in the user's cache directory, and refuses
to decorate a ``cache=True`` function when neither is writable ("no locator available"), which is the case for a
read-only install with a read-only home. Then the cache moves to a per-user directory under the system's temporary
directory; if even that is not writable, the kernels compile in every process (a warning says so).
"""

from __future__ import annotations

import getpass
import os
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
from numba import njit

_NO_LOCATOR = "no locator available"


def _temporary_cache_dir() -> str:
    try:
        user = getpass.getuser()
    except (KeyError, OSError):  # no name for this uid (containers)
        user = str(os.getuid()) if hasattr(os, "getuid") else "user"
    return str(Path(tempfile.gettempdir()) / f"sim_env-numba-cache-{user}")


def kernel(**options: Any) -> Callable[[Callable], Callable]:
    """``numba.njit(cache=True, nogil=True, **options)``, falling back as the module docstring says."""

    def decorate(func: Callable) -> Callable:
        try:
            return njit(cache=True, nogil=True, **options)(func)
        except RuntimeError as error:
            if _NO_LOCATOR not in str(error):
                raise
        if not numba.config.CACHE_DIR:
            numba.config.CACHE_DIR = _temporary_cache_dir()  # numba's user-provided locator reads it per function
            try:
                return njit(cache=True, nogil=True, **options)(func)
            except RuntimeError as error:
                if _NO_LOCATOR not in str(error):
                    raise
        warnings.warn(f"numba cannot cache {func.__qualname__} anywhere writable (package directory, user cache, "
                      f"{numba.config.CACHE_DIR}); it compiles in every process. Set NUMBA_CACHE_DIR to a writable "
                      "directory to cache it.", RuntimeWarning, stacklevel=2)  # fmt: skip
        return njit(cache=False, nogil=True, **options)(func)

    return decorate
