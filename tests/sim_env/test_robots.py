"""Robot behaviour against the original implementation's numbers.

See docs/behaviour.md#robots, docs/behaviour.md#motion-controller and docs/behaviour.md#measured-figures.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_env.infos import reward_terms, team_stats
from sim_env.robots.robot import RobotState


def test_straight_driving_is_about_one_millimetre_per_tick(scenario):
    s = scenario("lifting_1").place(robots=[((-0.3, 0.0), 0.0)])
    robot = s.sim.robots[0]
    x0 = robot.pose()[0]
    t0 = s.sim.ticks
    s.act((-0.3 + 0.297, 0.0))
    moved, ticks = robot.pose()[0] - x0, s.sim.ticks - t0
    # Reference: a 0.297 m end-effector target moved the robot 0.2216 m in 224 ticks (the standoff is 0.0735 m).
    assert moved == pytest.approx(0.297 - robot.spec.standoff, abs=0.004)
    assert 205 <= ticks <= 240
    assert moved / ticks == pytest.approx(0.001, rel=0.08)


def test_turning_is_about_three_degrees_per_tick(scenario):
    s = scenario("lifting_1").place(robots=[((0.2, 0.0), 0.0)])
    robot = s.sim.robots[0]
    t0 = s.sim.ticks
    s.act((0.2 - 0.3, 0.0))
    ticks = s.sim.ticks - t0
    # Reference: a target 0.3 m behind took about 290 ticks, 66 of them turning 179 degrees.
    assert 270 <= ticks <= 310
    assert abs(abs(robot.pose()[2]) - math.pi) < math.radians(3)


def test_lift_carry_and_drop_into_receptacle_earns_success_plus_partial(scenario):
    s = scenario("lifting_1").place(robots=[((0.1, 0.1), 0.0)], objects=[((0.24, 0.1), 0.4)])
    sim, robot = s.sim, s.sim.robots[0]
    # Select a point in the far half of the object: the lock-on must still lift it (DESIGN §6).
    s.act((0.24 + 0.015, 0.1 + 0.01), channel=1)
    assert robot.carrying
    cube_z = sim.objects.poses([robot.carried_object])[0, 2]
    assert cube_z == pytest.approx(0.062, abs=0.003)
    k = robot.carried_object
    before = sim.receptacle_distance(robot, sim.objects.poses([k])[0, :2])
    _, rewards, *_, infos = s.act((0.36, 0.25), channel=0)
    now = sim.objects.poses([k])[0, :2]
    carry_terms = reward_terms(infos[robot.name])
    assert carry_terms["partial"] == pytest.approx(2.0 * (before - sim.receptacle_distance(robot, now)), abs=1e-6)
    before_drop = sim.receptacle_distance(robot, now)
    gathered_before = sim.team_stats["objects_gathered"]
    _, rewards, *_, infos = s.act((0.44, 0.44), channel=1)
    terms = reward_terms(infos[robot.name])
    assert terms["success"] == 1.0
    assert terms["pointless_drop"] == 0.0
    # 1 + 2 x the distance decrease (the drop point is inside the receptacle, where the distance is ~0).
    assert rewards[robot.name] == pytest.approx(1.0 + 2.0 * before_drop, abs=0.03)
    assert sim.team_stats["objects_gathered"] == gathered_before + 1
    assert sim.objects.status[k] == 2


def test_drop_outside_receptacle_costs_a_quarter(scenario):
    s = scenario("lifting_1").place(robots=[((-0.2, -0.1), 0.0)], objects=[((-0.06, -0.1), 0.0)])
    robot = s.sim.robots[0]
    s.act((-0.06, -0.1), channel=1)
    assert robot.carrying
    _, rewards, *_, infos = s.act((-0.05, -0.1), channel=1)  # drop in place, far from the receptacle
    terms = reward_terms(infos[robot.name])
    assert not robot.carrying
    assert terms["pointless_drop"] == -0.25
    assert terms["success"] == 0.0
    assert s.sim.is_available(0)


def test_channel_zero_does_not_lift(scenario):
    s = scenario("lifting_1").place(robots=[((-0.2, -0.1), 0.0)], objects=[((-0.06, -0.1), 0.0)])
    s.act((-0.06, -0.1), channel=0)
    assert not s.sim.robots[0].carrying


def test_throws_land_about_a_quarter_metre_behind(scenario):
    s = scenario("throwing_1").place(robots=[((0.0, 0.0), 0.0)], objects=[((0.2, 0.0), 0.0)])
    sim, robot = s.sim, s.sim.robots[0]
    behind, lateral = [], []
    for i in range(16):
        robot.teleport((-0.1, 0.0), 0.0)
        sim.place_object(0, (0.05, 0.0), 0.0)
        for _ in range(10):
            sim.world.step()
        s.act((0.05, 0.0), channel=1)
        assert robot.state is RobotState.IDLE, f"throw {i} did not finish"
        x, y, h = robot.pose()
        ox, oy = sim.objects.poses([0])[0, :2]
        behind.append(-((ox - x) * math.cos(h) + (oy - y) * math.sin(h)))
        lateral.append(-(ox - x) * math.sin(h) + (oy - y) * math.cos(h))
    # Reference: 0.237 +- 0.045 m behind the robot centre (range 0.135-0.345), lateral std 0.085 m, over 40 throws.
    assert np.mean(behind) == pytest.approx(0.237, abs=0.05)
    assert 0.01 < np.std(behind) < 0.1
    assert 0.02 < np.std(lateral) < 0.15


def test_rescue_removes_its_object_with_success_reward(scenario):
    s = scenario("rescue_1", task="rescue").place(robots=[((0.0, 0.0), 0.0)], objects=[((0.15, 0.0), 0.7)])
    _, rewards, *_, infos = s.act((0.15 + 0.012, 0.0), channel=1)
    name = s.sim.robots[0].name
    assert reward_terms(infos[name])["success"] == 1.0
    assert reward_terms(infos[name])["partial"] == 0.0
    assert s.sim.objects.status[0] == 2
    assert team_stats(infos[name])["objects_gathered"] == 1


def test_driving_into_a_wall_is_an_obstacle_collision(scenario):
    s = scenario("pushing_1").place(robots=[((0.3, 0.0), 0.0)])
    _, rewards, *_, infos = s.act((0.56, 0.0))  # the selected point lies beyond the right wall
    name = s.sim.robots[0].name
    assert reward_terms(infos[name])["obstacle_collision"] == -0.25
    assert team_stats(infos[name])["obstacle_collisions"] == 1


def test_driving_away_from_a_wall_it_starts_against_is_not_penalised(scenario):
    # The backpack (0.0435 m behind the origin) touches the right wall; contacts in the first 5 mm are ignored.
    s = scenario("lifting_1").place(robots=[((0.5 - 0.0437, 0.0), math.pi)])
    _, rewards, *_, infos = s.act((0.1, 0.0))
    name = s.sim.robots[0].name
    assert reward_terms(infos[name])["obstacle_collision"] == 0.0


def test_robot_collision_penalises_the_moving_robot(scenario):
    s = scenario("lifting_2").place(robots=[((-0.2, 0.0), 0.0), ((0.05, 0.0), math.pi / 2)])
    first, second = s.sim.robots
    penalty = 0.0
    *_, infos = s.act((0.1, 0.0), robot=first)  # aim through the second robot; zero ticks pass: it is its turn
    *_, infos = s.act((0.05, 0.0), robot=second)  # the second turns in place
    for _ in range(20):
        penalty += reward_terms(infos[first.name])["robot_collision"]
        if infos[first.name]["ready"]:
            break
        *_, infos = s.act(s.sim.ready.pose()[:2])
    assert first.stats["robot_collisions"] == 1
    # Delivered once, at the step where the first robot is ready again.
    assert penalty == -1.0


def test_touching_an_obstacle_and_a_robot_in_one_tick_is_penalised_for_both(scenario):
    s = scenario("lifting_1").place(robots=[((0.0, 0.0), 0.0)])
    robot = s.sim.robots[0]
    robot.controller._collision_check = lambda x, y: (True, True)  # both kinds of contact in the same tick
    *_, infos = s.act((0.2, 0.0))
    terms, team = reward_terms(infos[robot.name]), team_stats(infos[robot.name])
    assert (terms["obstacle_collision"], terms["robot_collision"]) == (-0.25, -1.0)
    assert (team["obstacle_collisions"], team["robot_collisions"]) == (1, 1)
    assert (robot.stats["obstacle_collisions"], robot.stats["robot_collisions"]) == (1, 1)


def test_objects_pushed_into_the_receptacle_are_removed_and_counted(scenario):
    s = scenario("pushing_1").place(robots=[((0.15, 0.4), 0.0)], objects=[((0.25, 0.4), 0.0)])
    sim, robot = s.sim, s.sim.robots[0]
    _, rewards, *_, infos = s.act((0.47, 0.4))
    assert sim.objects.status[0] == 2
    assert team_stats(infos[robot.name])["objects_gathered"] == 1
    assert reward_terms(infos[robot.name])["success"] == 1.0
    assert reward_terms(infos[robot.name])["partial"] > 0.0


def test_objects_pushed_in_by_a_lifter_count_but_are_not_rewarded(scenario):
    s = scenario("lifting_1").place(robots=[((0.15, 0.4), 0.0)], objects=[((0.25, 0.4), 0.0)])
    sim, robot = s.sim, s.sim.robots[0]
    _, rewards, *_, infos = s.act((0.47, 0.4), channel=0)
    assert sim.objects.status[0] == 2
    assert team_stats(infos[robot.name])["objects_gathered"] == 1
    assert reward_terms(infos[robot.name])["success"] == 0.0


def test_pushers_partial_rewards_equal_looking_up_every_object(monkeypatch):
    """Objects still in their starting cell are skipped (decrease exactly 0): the rewards equal the full lookup."""
    import sim_env
    from benchmarks.bench_env import random_actions
    from sim_env.simulation.loop import Simulation

    checked = {"calls": 0, "changed": 0}
    original = Simulation._credit_pushers

    def checked_credit(self, tracked, start, available, xy, closest):
        before = {r.index: r.rewards.values["partial"] for r in self.robots}
        original(self, tracked, start, available, xy, closest)
        start_row = {int(k): i for i, k in enumerate(tracked)}
        for index in np.unique(closest):
            robot = self.robots[int(index)]
            rows = [i for i in np.flatnonzero(closest == index) if int(available[i]) in start_row]
            if not rows or not robot.type.credited_for_nearby_objects:
                continue
            origin = [start_row[int(available[i])] for i in rows]
            full = self.distance_decreases(robot, start[origin], xy[rows]).sum()
            expected = before[robot.index] + self.config.rewards.partial * float(full)
            assert robot.rewards.values["partial"] == expected
            checked["calls"] += 1
            checked["changed"] += int(full != 0.0)

    monkeypatch.setattr(Simulation, "_credit_pushers", checked_credit)
    env = sim_env.parallel_env("pushing_4-small_divider-ours", partial_observations=True)
    rng = np.random.default_rng(0)
    _, infos = env.reset(seed=0)
    for _ in range(120):
        _, _, _, _, infos = env.step(random_actions(env, infos, rng))
        if not env.agents:
            _, infos = env.reset()
    assert checked["calls"] > 50 and checked["changed"] > 5  # the rollout exercised both cases


def test_object_poses_are_read_again_after_every_tick_and_teleport(scenario):
    import pybullet as p

    s = scenario("pushing_1").place(robots=[((0.15, 0.4), 0.0)], objects=[((0.25, 0.4), 0.0)])
    sim = s.sim

    def direct():
        rows = []
        for body in sim.objects.ids:
            (x, y, z), q = p.getBasePositionAndOrientation(body, physicsClientId=sim.world.client)
            rows.append((x, y, z, p.getEulerFromQuaternion(q)[2]))
        return np.array(rows)

    before = sim.objects.poses()
    sim.place_object(0, (-0.2, -0.1), 0.3)  # a teleport
    moved = sim.objects.poses()
    assert moved[0, :2] == pytest.approx((-0.2, -0.1)) and not np.allclose(before[0], moved[0])
    s.act((0.47, 0.4))  # ticks: the robot drives over where the object was
    np.testing.assert_allclose(sim.objects.poses(), direct(), atol=1e-9)
    np.testing.assert_allclose(sim.objects.poses([1, 0]), direct()[[1, 0]], atol=1e-9)
