"""Layout geometry: room sizes, gaps, doors, tunnels, rooms, corners, receptacle, spawn sides.

See docs/behaviour.md#rooms-and-layouts.
"""

from __future__ import annotations

import numpy as np
import pytest

import sim_env
from sim_env.layouts import LAYOUTS, in_receptacle
from sim_env.layouts.base import CORNER_SIDE


def draw(name, seed=0, receptacle=True):
    return LAYOUTS[name](np.random.default_rng(seed), receptacle)


def x_extent(box):
    return box.center[0] - box.size[0] / 2, box.center[0] + box.size[0] / 2


def y_extent(box):
    return box.center[1] - box.size[1] / 2, box.center[1] + box.size[1] / 2


@pytest.mark.parametrize(("name", "size", "objects"), [
    ("small_empty", (1.0, 0.5), 10), ("small_divider", (1.0, 0.5), 10), ("large_empty", (1.0, 1.0), 20),
    ("large_doors", (1.0, 1.0), 20), ("large_tunnels", (1.0, 1.0), 20), ("large_rooms", (1.0, 1.0), 20),
])  # fmt: skip
def test_room_sizes_and_object_counts(name, size, objects):
    layout = draw(name)
    assert (layout.room_length, layout.room_width) == size
    assert layout.num_objects == objects
    walls = layout.walls()
    assert [w.size[0] for w in walls[:2]] == [1.4, 1.4]
    assert max(x_extent(walls[0])) == pytest.approx(-size[0] / 2)  # inner faces on the room boundary
    assert min(y_extent(walls[3])) == pytest.approx(size[1] / 2)


def test_small_divider_leaves_016_m_openings_and_splits_spawn_sides():
    for seed in range(20):
        layout = draw("small_divider", seed)
        (divider,) = layout.dividers
        lo, hi = y_extent(divider)
        assert lo - (-0.25) == pytest.approx(0.16) and 0.25 - hi == pytest.approx(0.16)
        x_off = layout.offsets["x_off"]
        assert -0.1 <= x_off <= 0.1 and divider.center[0] == x_off
        assert layout.robot_bounds == {"xmin": x_off + 0.025}
        assert layout.object_bounds == {"xmax": x_off - 0.025}


@pytest.mark.parametrize(("name", "thickness", "y_range"), [("large_doors", 0.05, 0.1), ("large_tunnels", 0.25, 0.05)])
def test_doors_and_tunnels_are_018_m_wide(name, thickness, y_range):
    for seed in range(20):
        layout = draw(name, seed)
        left, middle, right = sorted(layout.dividers, key=lambda b: b.center[0])
        assert all(b.size[1] == thickness for b in (left, middle, right))
        assert x_extent(middle)[0] - x_extent(left)[1] == pytest.approx(0.18)
        assert x_extent(right)[0] - x_extent(middle)[1] == pytest.approx(0.18)
        assert x_extent(left)[0] == pytest.approx(-0.5) and x_extent(right)[1] == pytest.approx(0.5)
        door_x = (x_extent(right)[0] + x_extent(middle)[1]) / 2
        assert 0.147 - 1e-9 <= door_x <= 0.247 + 1e-9
        y_off = layout.offsets["y_off"]
        assert abs(y_off) <= y_range
        assert layout.robot_bounds == {"ymin": y_off + thickness / 2}
        assert layout.object_bounds == {"ymax": y_off - thickness / 2}
        assert len(layout.corners) == 3 + 4  # three room corners (receptacle corner skipped) + four junctions


def test_doors_at_zero_offset_match_the_reference_numbers():
    class Zero:
        def uniform(self, lo, hi):
            return 0.0

    layout = LAYOUTS["large_doors"](Zero(), True)
    left, middle, right = sorted(layout.dividers, key=lambda b: b.center[0])
    assert middle.size[0] == pytest.approx(0.2133, abs=1e-4)
    assert left.size[0] == pytest.approx(0.2133, abs=1e-4)
    assert right.center[0] == pytest.approx(0.3933, abs=1e-4)
    assert layout.offsets["door_x"] == pytest.approx(0.1967, abs=1e-4)


def test_rooms_have_018_m_gaps_at_all_four_walls():
    for seed in range(20):
        layout = draw("large_rooms", seed)
        horizontal, top, bottom = layout.dividers
        assert x_extent(horizontal) == pytest.approx((-0.32, 0.32))
        assert y_extent(top)[1] == pytest.approx(0.32) and y_extent(bottom)[0] == pytest.approx(-0.32)
        assert y_extent(top)[0] == pytest.approx(y_extent(horizontal)[1])
        assert y_extent(bottom)[1] == pytest.approx(y_extent(horizontal)[0])
        assert layout.robot_bounds == {} and layout.object_bounds == {}
        assert len(layout.corners) == 3 + 4


def test_receptacle_top_right_for_foraging_and_absent_for_rescue():
    assert draw("small_empty").receptacle == pytest.approx((0.425, 0.175))
    assert draw("large_empty").receptacle == pytest.approx((0.425, 0.425))
    assert draw("large_empty", receptacle=False).receptacle is None
    assert len(draw("large_empty").corners) == 3
    assert len(draw("large_empty", receptacle=False).corners) == 4
    inside = in_receptacle(np.array([[0.38, 0.38], [0.36, 0.45], [0.45, 0.36]]), (0.425, 0.425))
    assert inside.tolist() == [True, False, False]


def test_rounded_corner_fills_the_corner_square():
    corner = draw("large_empty").corners[0]
    poly = corner.polygon()
    extent = np.ptp(poly, axis=0)
    assert extent == pytest.approx((CORNER_SIDE, CORNER_SIDE))


@pytest.mark.parametrize("name", ["small_divider", "large_doors", "large_tunnels"])
def test_robots_and_objects_spawn_on_opposite_sides(name):
    env = sim_env.parallel_env(team="lifting_4", layout=name)
    for seed in range(3):
        env.reset(seed=seed)
        sim = env.sim
        axis = 0 if name == "small_divider" else 1
        bound = sim.layout.robot_bounds
        robot_min = min(r.pose()[axis] for r in sim.robots)
        objects = sim.objects.poses()[:, axis]
        assert robot_min >= next(iter(bound.values())) + sim.robots[0].spec.radius - 1e-3
        assert objects.max() <= next(iter(sim.layout.object_bounds.values())) - 0.022 + 2e-3
    env.close()


@pytest.mark.parametrize("name", LAYOUTS.names())
def test_objects_settle_on_the_floor_and_never_spawn_in_the_receptacle(name):
    env = sim_env.parallel_env(team="lifting_4", layout=name)
    env.reset(seed=0)
    poses = env.sim.objects.poses()
    assert np.all(np.abs(poses[:, 2] - 0.022) < 0.005)
    assert not in_receptacle(poses[:, :2], env.sim.layout.receptacle).any()
    env.close()
