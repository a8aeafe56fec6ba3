"""The host-side controller, the safety layer and the loopback robots, on ground-truth poses (no camera yet)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sim_env
from sim_real.controller import ControllerSettings, ControlState, Move, Outcome, RealRobotController
from sim_real.driver import Effector, RobotDriver, body_velocity, wheel_speeds
from sim_real.errors import RealSetupError, SafetyStopError
from sim_real.loopback import LoopbackSettings, LoopbackWorld
from sim_real.safety import SafetyLayer, SafetySettings

DT = 0.1  # the control period


def _world(robots, objects=(), **settings):
    layout = sim_env.LAYOUTS["small_empty"](np.random.default_rng(0), True)
    return LoopbackWorld(layout, robots, list(objects), LoopbackSettings(**settings), seed=0)


def _run(world, name, controller, safety, steps=400):
    for _ in range(steps):
        pose = world.robot_pose(name)
        v, omega = controller.step(pose, DT)
        if controller.state is ControlState.EFFECTING:
            safety.effect(name, controller.move.effector)
            world.advance(world.settings.effector_time + world.settings.latency + DT)
            controller.finish(Outcome.REACHED)
        else:
            safety.drive(name, v, omega)
            world.advance(DT)
        if not controller.busy:
            return
    raise AssertionError(f"the move did not end in {steps} control steps (state {controller.state})")


def test_wheel_speeds_round_trip():
    left, right = wheel_speeds(0.1, 1.0, 0.1)
    assert (left, right) == pytest.approx((0.05, 0.15))
    assert body_velocity(left, right, 0.1) == pytest.approx((0.1, 1.0))


def test_the_loopback_driver_satisfies_the_protocol():
    world = _world({"lifting_0": ("lifting", (0.0, 0.0, 0.0))})
    assert isinstance(world.drivers["lifting_0"], RobotDriver)
    world.close()


def test_pure_pursuit_follows_a_bent_path_to_its_end_despite_wheel_noise():
    world = _world({"lifting_0": ("lifting", (-0.3, -0.1, math.pi / 2))})
    controller = RealRobotController()
    path = np.array([[-0.3, -0.1], [0.0, -0.1], [0.0, 0.15], [0.3, 0.15]])
    controller.start(Move(path))
    seen = set()
    safety = SafetyLayer(world.drivers)
    for _ in range(400):
        v, omega = controller.step(world.robot_pose("lifting_0"), DT)
        seen.add(controller.state)
        safety.drive("lifting_0", v, omega)
        world.advance(DT)
        if not controller.busy:
            break
    x, y, _ = world.robot_pose("lifting_0")
    assert controller.outcome is Outcome.REACHED
    assert math.hypot(x - 0.3, y - 0.15) < 0.02
    assert {ControlState.TURNING, ControlState.DRIVING, ControlState.SLOWING} <= seen
    world.close()


def test_a_robot_driving_into_a_wall_is_stuck():
    world = _world({"lifting_0": ("lifting", (0.35, 0.0, 0.0))})
    controller = RealRobotController()
    controller.start(Move(np.array([[0.35, 0.0], [0.8, 0.0]])))  # the wall is at x = 0.5
    _run(world, "lifting_0", controller, SafetyLayer(world.drivers))
    assert controller.outcome is Outcome.STUCK
    assert world.robot_pose("lifting_0")[0] < 0.5
    world.close()


def test_a_rescue_aligns_on_the_object_and_takes_it():
    world = _world({"rescue_0": ("rescue", (-0.2, 0.0, 0.0))}, objects=[(0.1, 0.03, 0.3)])
    controller = RealRobotController()
    stop = (0.1 - 0.0735, 0.03)
    controller.start(
        Move(np.array([[-0.2, 0.0], stop]), Effector.RESCUE),
        object_xy=lambda: world.object_poses().get(0, (None,))[:2] if 0 in world.object_poses() else None,
    )
    _run(world, "rescue_0", controller, SafetyLayer(world.drivers))
    assert 0 in world.removed
    world.close()


def test_lift_then_drop_moves_the_object():
    world = _world({"lifting_0": ("lifting", (0.0, 0.0, 0.0))}, objects=[(0.09, 0.0, 0.0)])
    driver = world.drivers["lifting_0"]
    driver.effect(Effector.LIFT)
    world.advance(1.0)
    assert driver.status().carrying and world.object_poses()[0][3] > 0.08  # on top: its top face 8 cm high
    driver.drive(0.0, 2.0)
    world.advance(0.8)
    driver.stop()
    driver.effect(Effector.DROP)
    world.advance(1.5)
    x, y, _, top = world.object_poses()[0]
    assert not driver.status().carrying and top < 0.05 and math.hypot(x - 0.09, y) > 0.03
    world.close()


def test_the_watchdog_stops_every_robot_on_a_frozen_camera():
    world = _world({"lifting_0": ("lifting", (-0.2, 0.0, 0.0)), "lifting_1": ("lifting", (-0.2, 0.15, 0.0))})
    safety = SafetyLayer(world.drivers, SafetySettings(pose_timeout=0.35))
    last_seen = 0.0
    with pytest.raises(SafetyStopError, match=r"stale poses \(lifting_0 0.4"):
        for step in range(20):
            now = step * DT
            if now < 0.5:
                last_seen = now  # the camera freezes at 0.5 s
            safety.check(now, {"lifting_0": now - last_seen, "lifting_1": now - last_seen})
            for name in world.drivers:
                safety.drive(name, 0.1, 0.0)
            world.advance(DT)
    assert step * DT == pytest.approx(0.8)  # frozen after 0.4 s, 0.4 s old at 0.8 s
    world.advance(0.2)  # the stop arrives after the link's latency
    before = {n: world.robot_pose(n) for n in world.drivers}
    world.advance(0.5)
    for n in world.drivers:
        assert math.hypot(world.robot_pose(n)[0] - before[n][0], world.robot_pose(n)[1] - before[n][1]) < 0.002
    with pytest.raises(SafetyStopError, match="tripped"):
        safety.drive("lifting_0", 0.1, 0.0)
    safety.reset()
    safety.drive("lifting_0", 0.1, 0.0)
    world.close()


def test_a_late_control_step_and_the_emergency_stop_stop_everything():
    world = _world({"lifting_0": ("lifting", (0.0, 0.0, 0.0))})
    safety = SafetyLayer(world.drivers, SafetySettings(command_timeout=0.3))
    safety.check(0.0, {"lifting_0": 0.0})
    with pytest.raises(SafetyStopError, match="control step late"):
        safety.check(0.5, {"lifting_0": 0.0})
    safety.reset()
    safety.emergency_stop("button")
    assert safety.tripped == "button"
    world.close()


def test_speeds_are_clamped_and_the_robot_stops_itself_without_commands():
    world = _world({"lifting_0": ("lifting", (-0.3, 0.0, 0.0))}, command_timeout=0.3)
    safety = SafetyLayer(world.drivers, SafetySettings(max_speed=0.05))
    safety.drive("lifting_0", 1.0, 0.0)  # asks 1 m/s, gets 0.05
    world.advance(1.0)
    x = world.robot_pose("lifting_0")[0]
    assert 0.0 < x + 0.3 < 0.05  # moved for 0.3 s + latency at most, at 5 cm/s
    assert world.drivers["lifting_0"].status().self_stopped
    world.close()


def test_bad_settings_are_refused():
    with pytest.raises(RealSetupError, match="min_speed <= max_speed"):
        ControllerSettings(min_speed=0.2, max_speed=0.1)
    with pytest.raises(RealSetupError, match="safety.pose_timeout must be positive"):
        SafetySettings(pose_timeout=0)
