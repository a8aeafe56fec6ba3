"""The per-tick contact check: the cell lookup and pose distances give the PyBullet broadphase's answers."""

import numpy as np
import pytest

import sim_env
from sim_env.core import Simulation
from sim_env.mapping.grid import MapGrid
from sim_env.world.proximity import CONTACT_SLACK, ObstacleNeighbourhoods, expanded_footprint


def test_an_expanded_footprint_holds_every_point_within_the_distance():
    square = np.array([(0.0, 0.0), (0.1, 0.0), (0.1, 0.1), (0.0, 0.1)])
    hull = expanded_footprint(square, 0.05)
    assert hull[:, 0].min() == pytest.approx(-0.05) and hull[:, 1].max() == pytest.approx(0.15)
    ring = np.stack([0.05 + 0.099 * np.cos(np.linspace(0, 6.28, 50)), 0.05 + 0.099 * np.sin(np.linspace(0, 6.28, 50))])
    for point in ring.T:  # within 0.05 of the square (its half-diagonal is 0.0707)
        edges = zip(hull, np.roll(hull, -1, axis=0), strict=True)
        inside = all((b[0] - a[0]) * (point[1] - a[1]) - (b[1] - a[1]) * (point[0] - a[0]) >= -1e-12 for a, b in edges)
        assert inside


def test_candidates_list_the_obstacles_near_a_cell_and_nothing_far_away():
    grid = MapGrid(1.0, 0.5)
    wall = np.array([(-0.5, -0.3), (0.5, -0.3), (0.5, -0.25), (-0.5, -0.25)])  # the lower wall's inner face
    post = np.array([(0.3, -0.1), (0.32, -0.1), (0.32, -0.08), (0.3, -0.08)])
    near = ObstacleNeighbourhoods(grid, [(7, wall), (9, post)])
    reach = 0.065
    assert near.candidates(0.0, -0.25 + reach + CONTACT_SLACK, reach) == (7,)
    assert near.candidates(0.0, 0.0, reach) == ()
    assert near.candidates(0.31, -0.02, reach) == (9,)
    assert near.candidates(0.31, -0.16, reach) == (7, 9)
    assert near.candidates(0.31, 0.1, reach) == ()
    assert near.candidates(5.0, 0.0, reach) is None  # off the grid: the caller falls back to the broadphase


@pytest.mark.parametrize(
    ("team", "layout"),
    [("lifting_4", "small_empty"), ("pushing_4", "small_divider"), ("lifting_2_throwing_2", "large_doors"),
     ("lifting_4", "large_rooms")],
)  # fmt: skip
def test_the_fast_contact_check_agrees_with_the_broadphase_on_every_tick(team, layout, monkeypatch):
    calls = {"checks": 0, "obstacle": 0, "robot": 0}
    fast = Simulation.classify_contacts

    def both(self, robot, x, y):
        got = fast(self, robot, x, y)
        assert got == self.classify_contacts_broadphase(robot, x, y)
        calls["checks"] += 1
        calls["obstacle"] += got[0]
        calls["robot"] += got[1]
        return got

    monkeypatch.setattr(Simulation, "classify_contacts", both)
    env = sim_env.parallel_env(team=team, layout=layout, partial_observations=False)
    rng = np.random.default_rng(1)
    _, infos = env.reset(seed=1)
    try:
        for _ in range(150):
            actions = {a: int(rng.integers(env.action_space(a).n)) for a in env.agents if infos[a]["ready"]}
            _, _, _, _, infos = env.step(actions)
            if not env.agents:
                _, infos = env.reset()
    finally:
        env.close()
    assert calls["checks"] > 1000
    # Random actions run into walls and into each other: both answers are exercised both ways.
    assert calls["obstacle"] > 0 and calls["robot"] > 0
