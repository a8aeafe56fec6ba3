"""Pictures of the scene: an overhead RGB frame with every robot's intended path, and a lazily opened window."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from sim_env.errors import InvalidArgumentError, MissingDependencyError
from sim_env.geometry.raster import SHIFT, fill_polygons, to_cv_points
from sim_env.perception.scene_shapes import object_polygons, robot_footprint
from sim_env.robots.robot import RobotState

if TYPE_CHECKING:
    from sim_env.simulation.loop import Simulation

SCALE = 4  # output pixels per map pixel
MARGIN_PX = 6
COLORS = {
    "floor": (242, 242, 242),
    "obstacle": (150, 150, 150),
    "receptacle": (230, 60, 60),
    "object": (237, 201, 72),
}
# One colour per robot (paths and outlines), readable on the light floor.
ROBOT_COLORS = [(31, 119, 180), (44, 160, 44), (148, 103, 189), (255, 127, 14), (23, 190, 207), (214, 39, 40),
                (140, 86, 75), (227, 119, 194)]  # fmt: skip


def scene_frame(sim: Simulation, scale: int = SCALE) -> np.ndarray:
    """An overhead RGB uint8 image of the room with objects, robots (heading marked) and intended paths."""
    grid = sim.grid
    small = np.zeros((*grid.shape, 3), np.uint8)
    room = sim.layout.room
    small[:] = COLORS["obstacle"]
    fill_polygons(small, grid, [room.polygon()], COLORS["floor"])
    fill_polygons(small, grid, sim.layout.obstacle_polygons(include_walls=False), COLORS["obstacle"])
    # Draw at the output scale so paths and outlines stay crisp.
    rows, cols = grid.shape
    big = cv2.resize(small, (cols * scale, rows * scale), interpolation=cv2.INTER_NEAREST)
    big_grid = type(grid)(grid.room_length, grid.room_width, grid.pixels_per_metre * scale)
    offset = np.array([(cols * scale - big_grid.shape[1]) / 2, (rows * scale - big_grid.shape[0]) / 2])
    if sim.has_receptacle:
        _fill(big, big_grid, offset, [sim.layout.receptacle_polygon()], COLORS["receptacle"])
    available = sim.objects.available()
    if len(available):
        _fill(big, big_grid, offset, list(object_polygons(sim.objects.poses(available))), COLORS["object"])
    for r in sim.robots:
        color = ROBOT_COLORS[r.index % len(ROBOT_COLORS)]
        pose = r.pose()
        if r.state is not RobotState.IDLE and len(r.intention):
            path = np.vstack([np.asarray(pose[:2])[None], r.intention[r.controller.index :]])
            pts = to_cv_points(big_grid, path) + np.round(offset * (1 << SHIFT)).astype(np.int32)
            cv2.polylines(big, [pts], False, color, 2, lineType=cv2.LINE_AA, shift=SHIFT)
            cv2.circle(big, tuple(int(v) for v in pts[-1]), 4 * (1 << SHIFT), color, 2, cv2.LINE_AA, SHIFT)
        footprint = robot_footprint(r.spec, pose, r.carrying)
        shade = tuple(int(255 * c) for c in r.spec.color[:3])
        polys = footprint.polygons()
        _fill(big, big_grid, offset, [polys[0], polys[-1]], shade)
        if r.carrying:
            _fill(big, big_grid, offset, [polys[1]], COLORS["object"])
        nose = np.array([pose[:2], np.asarray(pose[:2]) + 0.05 * np.array([np.cos(pose[2]), np.sin(pose[2])])])
        pts = to_cv_points(big_grid, nose) + np.round(offset * (1 << SHIFT)).astype(np.int32)
        cv2.polylines(big, [pts], False, color, 3, lineType=cv2.LINE_AA, shift=SHIFT)
    # Crop to the room plus a margin.
    i0 = (rows // 2 - int(room.ymax * grid.pixels_per_metre) - MARGIN_PX) * scale
    i1 = (rows // 2 - int(room.ymin * grid.pixels_per_metre) + MARGIN_PX) * scale
    j0 = (cols // 2 + int(room.xmin * grid.pixels_per_metre) - MARGIN_PX) * scale
    j1 = (cols // 2 + int(room.xmax * grid.pixels_per_metre) + MARGIN_PX) * scale
    return np.ascontiguousarray(big[i0:i1, j0:j1])


def _fill(image, grid, offset, polys, color) -> None:
    shift = np.round(offset * (1 << SHIFT)).astype(np.int32)
    for p in polys:  # one call each, so overlaps stay filled
        cv2.fillPoly(image, [to_cv_points(grid, p) + shift], color, lineType=cv2.LINE_AA, shift=SHIFT)


class Renderer:
    """Produces frames; in ``human`` mode it opens a matplotlib window on the first frame shown."""

    def __init__(self, mode: str):
        self.mode = mode
        self._figure = None
        self._image = None

    def frame(self, sim: Simulation) -> np.ndarray:
        return scene_frame(sim)

    def show(self, frame: np.ndarray) -> None:
        try:
            import matplotlib.pyplot as plt
        except ImportError as e:  # pragma: no cover - depends on the install
            raise MissingDependencyError(
                "render_mode='human' needs matplotlib: pip install 'spatial-intention-maps[viz]'"
            ) from e
        if self._figure is None:
            self._figure, ax = plt.subplots()
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None


def observation_image(observation: np.ndarray, names: tuple[str, ...], scale: int = 3, columns: int = 5) -> np.ndarray:
    """One agent's observation as a labelled RGB uint8 grid of its channels (as in the paper's figures).

    Each channel is shown with a perceptual colour map over its documented range ([0, 1]; [-1, 1] for the
    non-spatial channels); the agent sits at the centre of every tile, facing up.
    """
    observation = np.asarray(observation, dtype=np.float32)
    if observation.ndim != 3 or observation.shape[0] != len(names):
        raise InvalidArgumentError(
            f"observation of shape {observation.shape} does not match {len(names)} channel names"
        )
    tiles = []
    for layer, name in zip(observation, names, strict=True):
        low = -1.0 if name.endswith(("_right", "_forward")) else 0.0
        norm = np.clip((layer - low) / (1.0 - low), 0.0, 1.0)
        tile = cv2.applyColorMap((norm * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)[..., ::-1]
        tile = cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        label = np.full((22, tile.shape[1], 3), 255, np.uint8)
        cv2.putText(label, name, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(np.vstack([label, tile]))
    blank = np.full_like(tiles[0], 255)
    rows = []
    for start in range(0, len(tiles), columns):
        row = tiles[start : start + columns]
        row += [blank] * (columns - len(row)) if len(tiles) > columns else []
        rows.append(np.hstack(row))
    return np.ascontiguousarray(np.vstack(rows))


__all__ = ["Renderer", "observation_image", "scene_frame"]
