"""The overhead map's class values (docs/behaviour.md#observation-channels), one home for every reader.

The cameras write them into a robot's own map, the ground-truth raster paints them, the observation's
``overhead`` channel shows them: 0 unknown, 1/8 floor, 2/8 obstacle, 3/8 receptacle, 4/8 object, (5 + g)/8 a robot
of group g.
"""

from __future__ import annotations

UNKNOWN = 0.0
FLOOR, OBSTACLE, RECEPTACLE, OBJECT = 1 / 8, 2 / 8, 3 / 8, 4 / 8


def robot_group_value(group: int) -> float:
    """The overhead value of a robot of team group ``group`` (0-based)."""
    return (5 + group) / 8
