"""The env behaves exactly as recorded in benchmarks/results/behaviour_hashes.json (a subset here, all when slow).

A change that alters behaviour on purpose records new hashes with ``python -m benchmarks.behaviour_hashes --write``
and says so in its commit; any other change must leave every hash as it is. The hashes are bit-exact for one CPU
model (``numerics_platform``): on a platform with none recorded the comparisons are skipped, saying so, and the
last test below (a changed step changes the hash, the same run gives it twice) still runs.
"""

from __future__ import annotations

import json

import pytest

from benchmarks.behaviour_hashes import (
    EXPECTED,
    SCENARIOS,
    fingerprint,
    numerics_platform,
    recorded_for_platform,
    version_differences,
)

RECORDED = json.loads(EXPECTED.read_text())
FAST = ("pushing_4-small_empty-ground_truth", "lifting_2_pushing_2-small_empty-ramp")


def test_every_platform_records_every_scenario():
    assert RECORDED["platforms"], "no platform's hashes are recorded"
    for platform, recording in RECORDED["platforms"].items():
        assert sorted(recording["hashes"]) == sorted(SCENARIOS), platform


def test_platform_names_the_machine_and_cpu():
    machine, _, cpu = numerics_platform().partition("-")
    assert machine and cpu


def _check(name):
    platform = numerics_platform()
    mine = recorded_for_platform(RECORDED, platform)
    if mine is None:
        pytest.skip(
            f"no behaviour hashes recorded for this CPU ({platform}; recorded: "
            f"{', '.join(sorted(RECORDED['platforms']))}): record them with "
            "`python -m benchmarks.behaviour_hashes --write` on a commit whose behaviour is known"
        )
    differences = version_differences(mine)
    assert fingerprint(SCENARIOS[name], RECORDED["steps"]) == mine["hashes"][name], (
        f"{name} behaves differently on {platform}"
        + (f" (recorded with other library versions: {'; '.join(differences)})" if differences else "")
    )


@pytest.mark.parametrize("name", FAST)
def test_behaviour_is_as_recorded(name):
    _check(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(SCENARIOS) - set(FAST)))
def test_behaviour_is_as_recorded_everywhere(name):
    _check(name)


def test_a_changed_step_changes_the_hash():
    # Runs on every platform: the fingerprint tells one more step apart and is the same twice in one process.
    scenario = SCENARIOS["pushing_4-small_empty-ground_truth"]
    assert fingerprint(scenario, 20) != fingerprint(scenario, 21)
    assert fingerprint(scenario, 20) == fingerprint(scenario, 20)
