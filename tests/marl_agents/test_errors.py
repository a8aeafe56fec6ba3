"""Every refusal of marl_agents is a MarlAgentsError and still the builtin it refines."""

from __future__ import annotations

import pytest

import marl_agents
from marl_agents.config import train_config
from marl_agents.errors import CheckpointError, ConfigError, MarlAgentsError, WorkerError
from marl_agents.networks import build_network


@pytest.mark.parametrize(("error", "builtin"), [(ConfigError, ValueError), (CheckpointError, ValueError),
                                                (WorkerError, RuntimeError)])  # fmt: skip
def test_each_error_has_the_one_root_and_its_builtin(error, builtin):
    assert issubclass(error, MarlAgentsError) and issubclass(error, builtin)
    assert getattr(marl_agents, error.__name__) is error


def test_bad_config_and_network_names_raise_the_package_error():
    with pytest.raises(MarlAgentsError, match="unknown config key"):
        train_config("rescue_1-small_empty-base", bogus=1)
    with pytest.raises(MarlAgentsError, match="unknown network 'huge'"):
        build_network("huge", 4, 1)
