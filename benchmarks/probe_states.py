"""What the training probes read off a stored state: whether its robot carries an object (``qmap_probe``,
``replay_composition``, ``reward_fit``).

A lifting robot's own footprint, at the egocentric map's centre, is 1.0 in the ``agents`` channel while it carries
and 0.5 while it does not; every other type's footprint is always 1.0 and carries nothing (``carries_objects`` of
its robot type).
"""

from __future__ import annotations

import numpy as np

from sim_env.robots.types import ROBOT_TYPES

CENTRE = 48  # the robot's pixel in its egocentric 96 x 96 map
CARRYING = 0.75  # between a lifting robot's 0.5 (empty) and 1.0 (carrying)


def carrying(states, agents_channel: int, kind: str) -> np.ndarray:
    """Per state of ``kind``'s robots (N, C, H, W; NumPy or torch): whether the robot carries an object."""
    own = states[:, agents_channel, CENTRE, CENTRE]
    own = own.float().numpy() if hasattr(own, "numpy") else np.asarray(own, dtype=np.float32)  # torch or NumPy
    return (own > CARRYING) & ROBOT_TYPES[kind].carries_objects
