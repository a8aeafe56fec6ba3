"""``sim_env.testing``: the scenario of its docstring does what the docstring says."""

from __future__ import annotations

from sim_env.testing import Scenario


def test_the_documented_scenario_lifts_the_object():
    s = Scenario("lifting_1", layout="large_empty").place(robots=[((0.0, 0.0), 0.0)], objects=[((0.2, 0.0), 0.0)])
    try:
        assert not s.sim.robots[0].carrying
        s.act((0.2, 0.0), channel=1)
        assert s.sim.robots[0].carrying
    finally:
        s.env.close()
