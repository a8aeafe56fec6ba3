"""Fixtures shared by every test package (the scenario helpers themselves are ``sim_env.testing``'s)."""

from __future__ import annotations

import pytest

from sim_env.testing import Scenario


@pytest.fixture
def scenario():
    made = []

    def make(*args, **kwargs) -> Scenario:
        s = Scenario(*args, **kwargs)
        made.append(s)
        return s

    yield make
    for s in made:
        s.env.close()
