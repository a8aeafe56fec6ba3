"""Where an env's time goes: wall time per stage, recorded by the env itself while asked to (off by default).

    with env.profiler.recording():
        ...  # step the env
    env.profiler.seconds  # {"physics": ..., "camera": ..., "map_update": ..., "observation": ..., "paths": ...}

The stages (``STAGES``): physics ticks (``stepSimulation``, settling at reset included), camera captures, writing
them into the robots' own maps, building the deciding robot's observation, and shortest-path searches. A stage
entered inside another counts toward the outer one (a search made for an observation is observation time), so the
shares add up. While not recording, a stage costs one attribute test; physics ticks cost nothing at all.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from sim_env.errors import UnknownNameError

STAGES = ("physics", "camera", "map_update", "observation", "paths")


class _Untimed:
    """The stage of a profiler that is not recording: enters and leaves at no cost."""

    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc) -> bool:
        return False


_UNTIMED = _Untimed()


class _Stage:
    def __init__(self, profiler: Profiler, name: str):
        self.profiler = profiler
        self.name = name
        self.start = 0.0

    def __enter__(self) -> None:
        profiler = self.profiler
        if profiler._depth == 0:
            self.start = time.perf_counter()
        profiler._depth += 1

    def __exit__(self, *exc) -> bool:
        profiler = self.profiler
        profiler._depth -= 1
        if profiler._depth == 0:
            profiler.seconds[self.name] += time.perf_counter() - self.start
            profiler.calls[self.name] += 1
        return False


class Profiler:
    """Accumulated wall seconds and outermost calls per stage of one env, while ``recording``."""

    def __init__(self) -> None:
        self.recording_now = False
        self.seconds = dict.fromkeys(STAGES, 0.0)
        self.calls = dict.fromkeys(STAGES, 0)
        self._depth = 0
        self._stages = {name: _Stage(self, name) for name in STAGES}

    def stage(self, name: str):
        """A context manager timing ``name`` (one of ``STAGES``) while recording, and doing nothing otherwise."""
        if not self.recording_now:
            return _UNTIMED
        try:
            return self._stages[name]
        except KeyError:
            raise UnknownNameError("profiler stage", name, STAGES) from None

    def physics_step(self, step: Callable[[], None]) -> Callable[[], None]:
        """``step`` itself when not recording (the per-tick loop pays nothing), else ``step`` timed as physics."""
        if not self.recording_now:
            return step
        stage = self._stages["physics"]

        def timed_step() -> None:
            with stage:
                step()

        return timed_step

    @contextmanager
    def recording(self) -> Iterator[Profiler]:
        """Record from entering to leaving (the figures accumulate across recordings; ``clear`` zeroes them)."""
        self.recording_now = True
        try:
            yield self
        finally:
            self.recording_now = False

    def clear(self) -> None:
        self.seconds = dict.fromkeys(STAGES, 0.0)
        self.calls = dict.fromkeys(STAGES, 0)
