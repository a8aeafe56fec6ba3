"""The allocator settings of marl_agents.memory, each in a fresh process (they last for the process)."""

from __future__ import annotations

import subprocess
import sys

import pytest

# Eight activations of 4.8 MB allocated and freed ten times over, as an update's passes do; the page faults counted.
_CYCLES = """
import resource, sys
import numpy as np
from marl_agents.memory import keep_freed_memory
if sys.argv[1] == "keep" and not keep_freed_memory():
    raise SystemExit(3)
def cycle():
    arrays = [np.ones(1_200_000, np.float32) for _ in range(8)]
    del arrays
cycle()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    cycle()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _page_faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", _CYCLES, mode], capture_output=True, text=True)
    if out.returncode == 3:
        pytest.skip("the C library is not glibc: keep_freed_memory has nothing to set")
    out.check_returncode()
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_keep_freed_memory_serves_repeated_activations_without_fresh_pages():
    # Measured: 37,252 faults by default (each cycle's 38 MB comes back from the kernel zeroed), 0 kept.
    kept, plain = _page_faults("keep"), _page_faults("plain")
    assert plain > 10_000
    assert kept < plain / 20


_KEPT_THEN_TRIMMED = """
import os
import numpy as np
from marl_agents.memory import keep_freed_memory, trim_heap
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
assert keep_freed_memory()
start = rss()
arrays = [np.ones(1_200_000, np.float32) for _ in range(8)]
del arrays
kept = rss()
assert trim_heap()
print(kept - start, rss() - start)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_trim_heap_still_returns_the_kept_memory():
    out = subprocess.run([sys.executable, "-c", _KEPT_THEN_TRIMMED], capture_output=True, text=True, check=True)
    kept, trimmed = (int(v) for v in out.stdout.split()[-2:])
    assert kept > 30 * 2**20  # the freed 38 MB stayed in the heap
    assert trimmed < 5 * 2**20  # and malloc_trim gave it back
