"""Partial observability: each robot's map holds only what its own camera saw (docs/behaviour.md#camera-and-maps)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import maximum_filter, minimum_filter

import sim_env
from sim_env.geometry.classes import OBJECT
from sim_env.perception.agent_map import CameraMap
from sim_env.testing import Scenario


def fresh_map(sim, robot) -> CameraMap:
    """Forget what the robot has seen and look once from where it stands."""
    sim.maps[robot.index] = CameraMap(sim.grid, robot.spec.radius)
    sim.capture(robot)
    return sim.maps[robot.index]


def known_cells_world(sim, robot) -> np.ndarray:
    i, j = np.nonzero(sim.maps[robot.index].overhead)
    return sim.grid.pixel_to_world(i, j)


@pytest.mark.parametrize("layout", sim_env.LAYOUTS.names())
def test_at_the_first_decision_the_map_holds_only_the_camera_view(layout):
    env = sim_env.parallel_env(team="lifting_4", layout=layout, partial_observations=True)
    env.reset(seed=0)
    sim = env.sim
    for robot in sim.robots:
        x, y, h = robot.pose()
        cells = known_cells_world(sim, robot)
        assert len(cells) > 0, "the camera saw something (a robot facing a wall sees only its face)"
        ahead = (cells[:, 0] - x) * math.cos(h) + (cells[:, 1] - y) * math.sin(h)
        assert ahead.min() > 0.04  # nothing behind the camera (the first floor is ~0.086 m ahead)
        assert np.hypot(cells[:, 0] - x, cells[:, 1] - y).max() < 1.3
        room = sim.grid.room_mask(0.0)
        assert np.count_nonzero(sim.maps[robot.index].overhead[room]) < room.sum()  # not everything is known


@pytest.mark.parametrize("layout", sim_env.LAYOUTS.names())
def test_what_the_camera_saw_matches_the_ground_truth(layout):
    env = sim_env.parallel_env(team="lifting_4", layout=layout, partial_observations=True)
    env.reset(seed=1)
    sim = env.sim
    truth = env.observer.true_overhead()
    for robot in sim.robots:
        seen = sim.maps[robot.index].overhead
        known = seen > 0
        exact = (seen == truth) & known
        # Points on an obstacle's or object's face may land in the cell just in front of it (as in the
        # reference); every other observed cell must carry its true class.
        near = np.zeros_like(known)
        for value in np.unique(seen[known]):
            near |= (seen == value) & (maximum_filter(truth == value, size=3))
        assert np.all(exact | near | ~known)
        assert exact.sum() / known.sum() > 0.8


def test_the_map_grows_as_the_robot_turns_and_an_object_behind_it_appears_only_once_seen():
    s = Scenario("lifting_1", partial_observations=True)
    s.place(robots=[((0.0, 0.0), 0.0)], objects=[((-0.25, 0.05), 0.0)])
    sim, robot = s.sim, s.sim.robots[0]
    grid_map = fresh_map(sim, robot)
    object_cell = sim.grid.world_to_pixel((-0.25, 0.05))
    before = np.count_nonzero(grid_map.overhead)
    assert grid_map.overhead[object_cell] != OBJECT
    s.act((-0.1, 0.0))  # a point behind: the robot turns around (and drives a little)
    after = sim.maps[robot.index].overhead
    assert np.count_nonzero(after) > before * 1.3
    assert after[object_cell] == OBJECT


def test_occupancy_accumulates_and_feeds_the_robots_own_planner():
    s = Scenario("lifting_1", layout="small_divider", partial_observations=True)
    divider = s.sim.layout.dividers[0]
    s.place(robots=[((divider.center[0] + 0.25, 0.0), math.pi)])
    sim, robot = s.sim, s.sim.robots[0]
    grid_map = fresh_map(sim, robot)
    seen_obstacles = grid_map.occupancy.copy()
    assert seen_obstacles.sum() > 0  # the divider is in view
    assert not grid_map.planner.free[sim.grid.world_to_pixel(divider.center)]
    s.act((divider.center[0] + 0.3, 0.0))  # look the other way
    assert np.all(sim.maps[robot.index].occupancy >= seen_obstacles)


def test_other_robots_are_written_as_unknown():
    s = Scenario("lifting_2", partial_observations=True)
    s.place(robots=[((0.0, 0.0), 0.0), ((0.25, 0.0), 0.0)])
    sim, viewer = s.sim, s.sim.robots[0]
    grid_map = fresh_map(sim, viewer)
    i, j = sim.grid.world_to_pixel((0.25 - 0.01, 0.0))
    patch = grid_map.overhead[i - 1 : i + 2, j - 1 : j + 2]
    assert np.all(patch == 0.0)
    # ... while the observation still shows the other robot, painted from its true pose.
    obs, _ = s.env.observer.observe(viewer)
    assert obs[1].max() > 0 and minimum_filter(obs[0], 1).max() >= 0.625


def map_agreement(layout: str, seeds=(0, 1, 2)) -> float:
    """Share of the cells the rendered camera observed that the raycast camera's map holds the same value for."""
    from sim_env.perception.raycast import RaycastCamera

    agree = total = 0
    for seed in seeds:
        env = sim_env.parallel_env(team="lifting_4", layout=layout, partial_observations=True, camera="render")
        env.reset(seed=seed)
        sim = env.sim
        fast_camera = RaycastCamera(sim.camera.spec, sim.grid.pixels_per_metre)
        fast_camera.reset(sim)
        for robot in sim.robots:
            rendered = sim.maps[robot.index].overhead
            fast = CameraMap(sim.grid, robot.spec.radius)
            fast.integrate(fast_camera.capture(sim, robot))
            observed = rendered > 0
            agree += int((fast.overhead[observed] == rendered[observed]).sum())
            total += int(observed.sum())
        env.close()
    return agree / total


@pytest.mark.parametrize("layout", sim_env.LAYOUTS.names())
def test_raycast_camera_agrees_with_the_rendered_camera(layout):
    assert map_agreement(layout) >= 0.97


def test_raycast_camera_maps_match_in_an_episode():
    """Both cameras, same seed and actions: the maps stay alike as the robots move and look around."""
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    a = sim_env.parallel_env(team="lifting_2_throwing_2", layout="large_doors", partial_observations=True,
                             camera="render")  # fmt: skip
    b = sim_env.parallel_env(team="lifting_2_throwing_2", layout="large_doors", partial_observations=True,
                             camera="raycast")  # fmt: skip
    a.reset(seed=4)
    b.reset(seed=4)
    from sim_env.testing import random_actions

    for _ in range(30):
        a.step(random_actions(a, rng_a))
        b.step(random_actions(b, rng_b))
        if not a.agents or not b.agents:
            break
    for ra, rb in zip(a.sim.robots, b.sim.robots, strict=True):
        seen = a.sim.maps[ra.index].overhead > 0
        same = b.sim.maps[rb.index].overhead[seen] == a.sim.maps[ra.index].overhead[seen]
        assert same.mean() > 0.9


def test_a_view_with_no_face_in_it_is_captured():
    """Looking at open floor only (no wall, object or robot rises in view) must not fail."""
    s = Scenario("lifting_1", partial_observations=True)
    s.place(robots=[((-0.4, 0.0), 0.0)], spare=False)
    sim, robot = s.sim, s.sim.robots[0]
    # A camera far plane of 0.2 m sees floor only.
    from dataclasses import replace

    from sim_env.perception.raycast import RaycastCamera

    camera = RaycastCamera(replace(sim.camera.spec, far=0.2), sim.grid.pixels_per_metre)
    camera.reset(sim)
    grid_map = CameraMap(sim.grid, robot.spec.radius)
    grid_map.integrate(camera.capture(sim, robot))
    assert np.count_nonzero(grid_map.overhead) > 0
    assert not grid_map.occupancy.any()


def test_the_edges_of_several_polygons_at_once_equal_those_of_each():
    from sim_env.perception.raycast import polygons_edges

    def polygon_edges(polygon):
        return np.stack([polygon, np.roll(polygon, -1, axis=0)], axis=1)

    rng = np.random.default_rng(0)
    for _ in range(50):
        polygons = [rng.random((int(rng.integers(3, 9)), 2)) for _ in range(int(rng.integers(1, 5)))]
        np.testing.assert_array_equal(polygons_edges(polygons), np.concatenate([polygon_edges(p) for p in polygons]))
