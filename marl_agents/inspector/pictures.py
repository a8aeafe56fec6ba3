"""The inspector's own pictures: the clickable action map, and the composed frame that downloads and GIFs hold.

The scene, the labelled observation channels and the Q-maps come from the package's renderers
(``env.render()``, ``sim_env.rendering.observation_image``, ``marl_agents.qmaps``); this module only lays them out.
"""

from __future__ import annotations

import cv2
import numpy as np

from marl_agents.qmaps import q_map_image

ACTION_MAP_SCALE = 4  # screen pixels per action-map pixel: 96 x 96 -> 384 x 384
LAST_ACTION_COLOR = (255, 140, 0)
GREEDY_COLOR = (255, 60, 60)
AGENTS_TINT = np.array([60, 110, 220], np.float32)


def action_map_image(observation: np.ndarray, names: tuple[str, ...], last: tuple[int, int] | None = None,
                     greedy: tuple[int, int] | None = None) -> np.ndarray:  # fmt: skip
    """The agent's egocentric map (overhead channel in grey, robots tinted blue), 384 px square.

    Its pixels are the action map's: a click at (x, y) is row ``y // 4``, column ``x // 4``. ``last`` (a cross) is the
    pixel of the action the agent took on this observation, ``greedy`` (a circle) the policy's best one.
    """
    index = {name: i for i, name in enumerate(names)}
    # The overhead classes lie in [0, 0.625] (0: not seen yet): stretched, so that the floor and objects show.
    grey = np.clip(observation[index.get("overhead", 0)] / 0.6, 0.0, 1.0)
    rgb = np.repeat((grey * 215 + 40)[..., None], 3, axis=2)
    if "agents" in index:
        weight = np.clip(observation[index["agents"]], 0.0, 1.0)[..., None]
        rgb = rgb * (1 - 0.7 * weight) + AGENTS_TINT * 0.7 * weight
    size = observation.shape[-1] * ACTION_MAP_SCALE
    image = cv2.resize(rgb.astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST)
    half = ACTION_MAP_SCALE // 2
    if greedy is not None:
        center = (greedy[1] * ACTION_MAP_SCALE + half, greedy[0] * ACTION_MAP_SCALE + half)
        cv2.circle(image, center, 7, GREEDY_COLOR, 2, cv2.LINE_AA)
    if last is not None:
        center = (last[1] * ACTION_MAP_SCALE + half, last[0] * ACTION_MAP_SCALE + half)
        cv2.drawMarker(image, center, LAST_ACTION_COLOR, cv2.MARKER_CROSS, 14, 2, cv2.LINE_AA)
    return image


def frame_image(scene: np.ndarray, agent: str, q: np.ndarray | None, action: int | None,
                action_map: np.ndarray) -> np.ndarray:  # fmt: skip
    """The scene beside the followed agent's Q-map (max over channels, as ``marl-enjoy`` draws it) or, without a
    trained policy, its action map; the agent's name in the corner. All frames of one env have one size."""
    height = scene.shape[0]
    if q is not None:
        panel = q_map_image(q, action, height)
    else:
        panel = cv2.resize(action_map, (height, height), interpolation=cv2.INTER_NEAREST)
    panel = np.ascontiguousarray(panel)
    cv2.putText(panel, agent, (6, height - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
    return np.concatenate([scene, panel], axis=1)


def png(image: np.ndarray) -> bytes:
    """RGB uint8 to PNG bytes."""
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 RGB array
        raise RuntimeError("OpenCV could not encode the picture as PNG")
    return data.tobytes()


def from_png(data: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
