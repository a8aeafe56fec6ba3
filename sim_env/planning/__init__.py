"""Path planning on a robot's own map: configuration space, shortest paths and distance fields."""
