"""The public helpers' refusals are SimEnvErrors (and the builtin a caller would expect)."""

from __future__ import annotations

import numpy as np
import pytest

from sim_env.actions import action_for_target
from sim_env.errors import InfoKeyError, InvalidArgumentError, SimEnvError
from sim_env.infos import team_stats
from sim_env.registry import Registry
from sim_env.rendering import observation_image


def test_a_target_outside_the_action_map_is_an_invalid_argument():
    with pytest.raises(InvalidArgumentError, match="outside the agent's 96 x 96 px action map"):
        action_for_target((0.0, 0.0, 0.0), (5.0, 0.0))


def test_an_observation_that_does_not_match_its_names_is_an_invalid_argument():
    with pytest.raises(InvalidArgumentError, match="does not match 2 channel names"):
        observation_image(np.zeros((3, 96, 96), np.float32), ("overhead", "agents"))


def test_an_info_without_the_keys_is_an_info_key_error():
    with pytest.raises(InfoKeyError, match="is not in this info") as caught:
        team_stats({"ready": True})
    assert isinstance(caught.value, KeyError) and isinstance(caught.value, SimEnvError)


def test_a_registry_raises_its_own_error_type_and_replaces_an_entry_for_a_block():
    class WidgetError(ValueError):
        pass

    registry: Registry[int] = Registry("widget", error=WidgetError)
    registry.register("spanner", 1)
    with pytest.raises(WidgetError, match="unknown widget 'spaner' \\(did you mean 'spanner'\\?\\)"):
        registry["spaner"]
    with registry.replaced("spanner", 2):
        assert registry["spanner"] == 2
    assert registry["spanner"] == 1


def test_a_name_registered_twice_is_refused():
    registry: Registry[int] = Registry("widget")
    registry.register("a", 1)
    with pytest.raises(InvalidArgumentError, match="widget 'a' is already registered"):
        registry.register("a", 2)
