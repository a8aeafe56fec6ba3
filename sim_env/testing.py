"""Scripted scenarios for tests of the env and of code built on it: robots and objects placed by hand.

from sim_env.testing import Scenario
s = Scenario("lifting_1", layout="large_empty").place(robots=[((0.0, 0.0), 0.0)], objects=[((0.2, 0.0), 0.0)])
s.act((0.2, 0.0), channel=1)  # the lifting robot drives to the object and lifts it
"""

from __future__ import annotations

import numpy as np

import sim_env
from sim_env.actions import action_for_target

SPARE_OBJECT_XY = (-0.45, -0.45)  # a far corner of the large room, so episodes do not end by themselves


class Scenario:
    """An env whose robots and objects are placed by hand; ``act`` commands the ready robot toward a point."""

    def __init__(self, team: str, layout: str = "large_empty", task: str = "foraging", seed: int = 0, **kwargs):
        # Behaviour scenarios plan on the true map unless a test asks for cameras.
        kwargs.setdefault("partial_observations", False)
        self.env = sim_env.parallel_env(team=team, layout=layout, task=task, **kwargs)
        self.env.reset(seed=seed)
        self.sim = self.env.sim

    def place(self, robots=(), objects=(), spare: bool = True) -> Scenario:
        """Place robots [(xy, heading)] and objects [(xy, yaw)]; every other object is removed (one spare kept)."""
        sim = self.sim
        for robot, (xy, heading) in zip(sim.robots, robots, strict=False):
            robot.teleport(xy, heading)
        keep = list(objects) + ([(SPARE_OBJECT_XY, 0.0)] if spare else [])
        for k in range(len(sim.objects)):
            if k < len(keep):
                sim.place_object(k, *keep[k])
            else:
                sim.objects.remove(k)
        for _ in range(20):
            sim.world.step()
        return self

    @property
    def ready(self):
        return self.sim.ready

    def act(self, target, channel: int = 0, robot=None):
        """Give the ready robot (it must be ``robot`` if given) the action selecting ``target``; one env step."""
        ready = self.sim.ready
        assert ready is not None
        if robot is not None:
            assert ready is robot, f"{ready.name} is ready, not {robot.name}"
        action = action_for_target(ready.pose(), target, channel)
        return self.env.step({ready.name: action})

    def step_until_ready(self, robot, target, channel: int = 0, max_steps: int = 50):
        """Keep giving other ready robots 'stay' actions until ``robot`` is ready."""
        for _ in range(max_steps):
            if self.sim.ready is robot:
                return
            other = self.sim.ready
            self.act(other.pose()[:2], 0)
        raise AssertionError(f"{robot.name} never became ready")


def random_actions(env, rng: np.random.Generator) -> dict[str, int]:
    """A uniformly random action for every live agent of ``env``."""
    return {a: int(rng.integers(env.action_space(a).n)) for a in env.agents}
