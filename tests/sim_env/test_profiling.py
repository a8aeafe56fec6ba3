"""The env's stage profiler: off by default, records while asked, outer stages own nested ones."""

from __future__ import annotations

import numpy as np
import pytest

import sim_env
from sim_env.errors import UnknownNameError
from sim_env.profiling import STAGES, Profiler
from sim_env.testing import random_actions


def test_a_profiler_records_only_while_recording_and_the_outer_stage_owns_a_nested_one():
    profiler = Profiler()
    with profiler.stage("camera"):
        pass
    assert profiler.seconds == dict.fromkeys(STAGES, 0.0)
    with profiler.recording(), profiler.stage("observation"), profiler.stage("paths"):
        pass
    assert profiler.seconds["observation"] > 0 and profiler.calls["observation"] == 1
    assert profiler.seconds["paths"] == 0.0 and profiler.calls["paths"] == 0
    assert not profiler.recording_now
    profiler.clear()
    assert profiler.calls == dict.fromkeys(STAGES, 0)


def test_physics_steps_are_untouched_unless_recording():
    profiler = Profiler()

    def step():
        return None

    assert profiler.physics_step(step) is step
    with profiler.recording():
        timed = profiler.physics_step(step)
        timed()
    assert timed is not step and profiler.calls["physics"] == 1


def test_an_unknown_stage_is_refused_by_name():
    with Profiler().recording() as profiler, pytest.raises(UnknownNameError, match="unknown profiler stage 'render'"):
        profiler.stage("render")


def test_the_env_times_its_stages_while_recording_and_nothing_otherwise():
    env = sim_env.parallel_env(team="lifting_2", layout="small_empty")
    try:
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        env.step(random_actions(env, rng))
        assert env.profiler.seconds == dict.fromkeys(STAGES, 0.0)
        with env.profiler.recording():
            for _ in range(5):
                env.step(random_actions(env, rng))
        assert all(env.profiler.calls[stage] > 0 for stage in ("physics", "camera", "map_update", "observation"))
        assert env.profiler.seconds["physics"] > 0
    finally:
        env.close()
