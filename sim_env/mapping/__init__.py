"""Global map grid, configuration spaces and shortest paths."""

from .grid import MapGrid
from .planning import NoFreeSpaceError, PathPlanner

__all__ = ["MapGrid", "NoFreeSpaceError", "PathPlanner"]
