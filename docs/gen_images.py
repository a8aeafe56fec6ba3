"""Render the documentation's pictures with the package itself: the six layouts and observation channels.

python docs/gen_images.py            # writes docs/images/*.png (run by `nox -s docs` and the docs test)
"""

from __future__ import annotations

import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

import sim_env
from sim_env.rendering import observation_image, scene_frame

OUT = Path(__file__).resolve().parent / "images"
OBSERVATION_VARIANTS = ("ours", "base", "history", "spatial", "nonspatial", "predicted")


def layouts() -> list[Path]:
    paths = []
    for layout in sim_env.LAYOUTS.names():
        env = sim_env.parallel_env(team="lifting_4", layout=layout, partial_observations=False)
        env.reset(seed=0)
        path = OUT / f"layout_{layout}.png"
        imageio.imwrite(path, scene_frame(env.sim))
        env.close()
        paths.append(path)
    return paths


def observations(steps: int = 12) -> list[Path]:
    paths = []
    for variant in OBSERVATION_VARIANTS:
        env = sim_env.parallel_env(f"lifting_4-small_divider-{variant}")
        observations, infos = env.reset(seed=0)
        rng = np.random.default_rng(0)
        for _ in range(steps):
            agent = next(a for a, i in infos.items() if i["ready"])
            observations, _, _, _, infos = env.step({agent: int(rng.integers(env.action_space(agent).n))})
        agent = next(a for a, i in infos.items() if i["ready"])
        path = OUT / f"observation_{variant}.png"
        imageio.imwrite(path, observation_image(observations[agent], env.channel_names()))
        env.close()
        paths.append(path)
    return paths


def main() -> int:
    OUT.mkdir(exist_ok=True)
    written = layouts() + observations()
    print(f"wrote {len(written)} images to {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
