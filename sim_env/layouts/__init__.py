"""Room layouts: geometry as data, one builder per layout, found through ``LAYOUTS``."""

from sim_env.layouts.base import Box, Corner, LayoutGeometry, Region, in_receptacle
from sim_env.layouts.rooms import LAYOUTS

__all__ = ["LAYOUTS", "Box", "Corner", "LayoutGeometry", "Region", "in_receptacle"]
