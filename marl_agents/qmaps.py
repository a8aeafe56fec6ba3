"""Pictures of Q-value maps, shared by ``marl-enjoy`` (one frame per decision) and ``marl-inspect`` (live panels).

A Q-map is a network's output for one agent's state: (C, 96, 96), one map per action channel, in the agent's
egocentric frame (it sits at the centre facing up). Drawn with viridis, brightest where the agent expects the most
return; a marked pixel is the action taken (or the greedy one).
"""

from __future__ import annotations

import cv2
import numpy as np

MARK_COLOR = (255, 60, 60)


def _viridis(normed: np.ndarray) -> np.ndarray:
    import matplotlib

    return (matplotlib.colormaps["viridis"](normed)[..., :3] * 255).astype(np.uint8)


def q_map_image(q: np.ndarray, action: int | None, height: int, channel: int | None = None,
                value_range: tuple[float, float] | None = None) -> np.ndarray:  # fmt: skip
    """``q`` (C, 96, 96) to an RGB image ``height`` pixels square, with the pixel of ``action`` marked.

    ``channel=None`` shows the maximum over the action channels (what the greedy choice compares); a channel index
    shows that channel alone. ``value_range`` fixes the colour scale (so that several channels' pictures compare);
    by default it is the shown map's own minimum and maximum, printed in the corner. ``action`` (a flat index over
    (C, 96, 96)) is marked only on the channel it belongs to, or on the maximum picture; None marks nothing.
    """
    shown = q.max(axis=0) if channel is None else q[channel]
    lo, hi = value_range if value_range is not None else (float(shown.min()), float(shown.max()))
    normed = np.clip((shown - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(shown)
    image = cv2.resize(_viridis(normed), (height, height), interpolation=cv2.INTER_NEAREST)
    size = q.shape[-1]
    if action is not None:
        action_channel, rest = divmod(int(action), size * size)
        if channel is None or channel == action_channel:
            row, col = divmod(rest, size)
            scale = height / size
            center = (int((col + 0.5) * scale), int((row + 0.5) * scale))
            cv2.circle(image, center, max(3, height // 60), MARK_COLOR, 2)
    cv2.putText(image, f"Q in [{lo:.2f}, {hi:.2f}]", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
    return image


def colour_bar(lo: float, hi: float, height: int, width: int = 64) -> np.ndarray:
    """A vertical viridis scale from ``lo`` (bottom) to ``hi`` (top), labelled at both ends, ``height`` px tall."""
    ramp = np.linspace(1.0, 0.0, height)[:, None].repeat(16, axis=1)
    bar = np.full((height, width, 3), 255, np.uint8)
    bar[:, 4:20] = _viridis(ramp)
    for text, y in ((f"{hi:.2f}", 14), (f"{lo:.2f}", height - 6)):
        cv2.putText(bar, text, (22, y), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return bar
