"""The four robot types, registered by name; each declares its capabilities and its end-effector behaviour.

The simulation and the tasks never ask which type a robot is: they call these hooks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sim_env.layouts.base import OBJECT_SIZE
from sim_env.registry import Registry
from sim_env.robots.spec import CARRY_HEIGHT, DROP_HEIGHT, HEIGHT, RobotSpec
from sim_env.tasks.rewards import partial_reward, pointless_drop_penalty

if TYPE_CHECKING:
    from sim_env.robots.robot import Robot, RobotServices

DROP_WAIT_TICKS = 30
THROW_WAIT_TICKS = 100
THROW_FORCE_X = (5.5, 0.75)  # N, mean and std, backwards along the robot's heading
THROW_FORCE_Y = (1.5, 0.75)  # N, sideways, with a random sign
THROW_TORQUE = (0.0, -0.03, 0.0)


class RobotType:
    """Base behaviour: move only. Subclasses override the end-effector hooks."""

    spec: RobotSpec
    #: whether objects whose closest robot is this one are credited to it (pushing: the objects it pushes)
    credited_for_nearby_objects = False
    #: whether this type earns partial (distance) rewards at all
    earns_partial_rewards = True
    #: whether a robot of this type can hold an object while it moves (its footprint's value then says so)
    carries_objects = False

    def locks_onto_objects(self, robot: Robot) -> bool:
        """Whether a channel-1 action should aim at the object under the selected point."""
        return False

    def on_reached(self, robot: Robot, sim: RobotServices) -> int:
        """End-effector logic when a move ends normally; returns the ticks to wait while manipulating."""
        return 0

    def on_manipulation_done(self, robot: Robot, sim: RobotServices) -> None:
        """Called when the manipulation wait ends (or at episode end)."""

    def agent_map_value(self, robot: Robot) -> float:
        """Value of this robot's footprint in the agent map."""
        return 1.0


class PushingRobot(RobotType):
    spec = RobotSpec("pushing", 0.070, (0.1765, 0.1765, 0.1765, 1.0), action_channels=1, has_hooks=False)
    credited_for_nearby_objects = True


class _GraspingRobot(RobotType):
    """Shared lock-on: channel 1 aims at the object under the selected point and acts if it is in reach."""

    def locks_onto_objects(self, robot: Robot) -> bool:
        return True

    def _graspable(self, robot: Robot, sim: RobotServices) -> int | None:
        k = robot.locked_object
        if robot.channel != 1 or k is None or not sim.is_available(k):
            return None
        if not robot.within_reach() or not robot.object_in_grasp(k):
            return None
        return k


class LiftingRobot(_GraspingRobot):
    spec = RobotSpec("lifting", 0.065, (0.3529, 0.3529, 0.3529, 1.0), action_channels=2, has_hooks=True)
    carries_objects = True

    def locks_onto_objects(self, robot: Robot) -> bool:
        return not robot.carrying

    def agent_map_value(self, robot: Robot) -> float:
        return 1.0 if robot.carrying else 0.5

    def on_reached(self, robot: Robot, sim: RobotServices) -> int:
        if robot.carrying:
            self._credit_carry(robot, sim)
            if robot.channel == 1:
                return self._drop(robot, sim)
            return 0
        k = self._graspable(robot, sim)
        if k is not None:
            self._lift(robot, sim, k)
        return 0

    def _credit_carry(self, robot: Robot, sim: RobotServices) -> None:
        now = tuple(sim.objects.poses([robot.carried_object])[0, :2])
        decrease = sim.distance_decrease(robot, robot.carry_reference_xy, now)
        robot.rewards.add("partial", partial_reward(decrease, sim.config.rewards))
        robot.carry_reference_xy = now

    def _lift(self, robot: Robot, sim: RobotServices, k: int) -> None:
        x, y, h = robot.pose()
        sim.objects.hold(k)
        body = sim.objects.ids[k]
        fwd = self.spec.carry_forward
        sim.world.teleport(body, sim.forward_point(x, y, h, fwd, CARRY_HEIGHT), h)
        robot.carried_constraint = sim.world.attach(robot.body.body_id, body, (fwd, 0, CARRY_HEIGHT))
        robot.carried_object = k
        robot.carry_reference_xy = tuple(sim.objects.poses([k])[0, :2])
        sim.register_robot_body(body, robot)

    def _drop(self, robot: Robot, sim: RobotServices) -> int:
        k = robot.carried_object
        body = sim.objects.ids[k]
        sim.world.detach(robot.carried_constraint)
        sim.unregister_robot_body(body)
        robot.carried_object = robot.carried_constraint = robot.carry_reference_xy = None
        x, y, h = robot.pose()
        drop = sim.forward_point(x, y, h, self.spec.drop_forward, DROP_HEIGHT)
        sim.world.teleport(body, drop, h)
        # The drop is judged where the object is released, not where it comes to rest (docs/behaviour.md#robots).
        if sim.in_receptacle(drop[:2]):
            sim.gather_object(k, robot, rewarded=True)
        else:
            sim.objects.release(k)
            robot.rewards.add("pointless_drop", pointless_drop_penalty(sim.config.rewards))
        return DROP_WAIT_TICKS


class ThrowingRobot(_GraspingRobot):
    spec = RobotSpec("throwing", 0.071, (0.5294, 0.5294, 0.5294, 1.0), action_channels=2, has_hooks=True)

    def on_reached(self, robot: Robot, sim: RobotServices) -> int:
        k = self._graspable(robot, sim)
        if k is None:
            return 0
        x, y, h = robot.pose()
        sim.objects.hold(k)
        robot.thrown_object = k
        robot.thrown_start_xy = tuple(sim.objects.poses([k])[0, :2])
        body = sim.objects.ids[k]
        sim.world.teleport(body, sim.forward_point(x, y, h, -0.0135, HEIGHT + OBJECT_SIZE), h)
        rng = sim.throw_rng
        fx = rng.normal(*THROW_FORCE_X)
        fy = rng.normal(*THROW_FORCE_Y) * (1 if rng.random() < 0.5 else -1)
        # A one-tick push backwards in the object's frame (aligned with the robot), plus a little spin.
        sim.world.push(body, (-fx, -fy, 0.0), THROW_TORQUE)
        return THROW_WAIT_TICKS

    def on_manipulation_done(self, robot: Robot, sim: RobotServices) -> None:
        k = robot.thrown_object
        if k is None:
            return
        landing = tuple(sim.objects.poses([k])[0, :2])
        decrease = sim.distance_decrease(robot, robot.thrown_start_xy, landing)
        robot.rewards.add("partial", partial_reward(decrease, sim.config.rewards))
        robot.thrown_object = robot.thrown_start_xy = None
        if sim.in_receptacle(landing):
            sim.gather_object(k, robot, rewarded=True)
        else:
            sim.objects.release(k)


class RescueRobot(_GraspingRobot):
    spec = RobotSpec("rescue", 0.065, (0.3529, 0.3529, 0.3529, 1.0), action_channels=2, has_hooks=True)
    earns_partial_rewards = False

    def on_reached(self, robot: Robot, sim: RobotServices) -> int:
        k = self._graspable(robot, sim)
        if k is not None:
            sim.gather_object(k, robot, rewarded=True)
        return 0


ROBOT_TYPES: Registry[RobotType] = Registry("robot type")
for _cls in (LiftingRobot, PushingRobot, ThrowingRobot, RescueRobot):
    ROBOT_TYPES.register(_cls.spec.name, _cls())
