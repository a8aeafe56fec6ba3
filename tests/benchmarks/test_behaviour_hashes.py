"""The env behaves exactly as recorded in benchmarks/results/behaviour_hashes.json (a subset here, all when slow).

A change that alters behaviour on purpose records new hashes with ``python -m benchmarks.behaviour_hashes --write``
and says so in its commit; any other change must leave every hash as it is.
"""

from __future__ import annotations

import json

import pytest

from benchmarks.behaviour_hashes import EXPECTED, SCENARIOS, fingerprint, version_differences

RECORDED = json.loads(EXPECTED.read_text())
FAST = ("pushing_4-small_empty-ground_truth", "lifting_2_pushing_2-small_empty-ramp")


def test_every_scenario_has_a_recorded_hash():
    assert sorted(RECORDED["hashes"]) == sorted(SCENARIOS)


def _check(name):
    differences = version_differences(RECORDED)
    assert fingerprint(SCENARIOS[name], RECORDED["steps"]) == RECORDED["hashes"][name], (
        f"{name} behaves differently"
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
    scenario = SCENARIOS["pushing_4-small_empty-ground_truth"]
    assert fingerprint(scenario, 20) != fingerprint(scenario, 21)
    assert fingerprint(scenario, 20) == fingerprint(scenario, 20)
