"""``marl-enjoy <run>``: one episode of a trained policy as a GIF (or MP4), each decision's Q-value map beside it.

    marl-enjoy runs/my_run --out episode.gif --seed 3

Each frame is the overhead scene (every robot's intended path drawn) next to the deciding agent's Q-value map: the
maximum over its action channels, in its egocentric frame (it sits at the centre facing up), brightest where it
expects the most return, with the chosen pixel marked.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import cv2
import numpy as np
from tqdm.auto import tqdm

from marl_agents.checkpoint import CheckpointError
from marl_agents.config import ConfigError
from marl_agents.evaluate import EVAL_SEED_OFFSET, load_policy
from marl_agents.qmaps import q_map_image
from sim_env.cli import CommandParser, bounded_int, refuse
from sim_env.errors import SimEnvError
from sim_env.infos import team_stats

VIDEO_SUFFIXES = (".gif", ".mp4")


def record_episode(run_dir: Path, out: Path, seed: int = 0, max_steps: int = 400, progress: bool = True) -> dict:
    """Play one test episode with the run's latest policy and write it to ``out``; returns the episode's stats."""
    import imageio.v2 as imageio

    from marl_agents.trainer import make_env

    if out.suffix not in VIDEO_SUFFIXES:
        raise ConfigError(f"output {out} must end in one of {', '.join(VIDEO_SUFFIXES)}")
    if out.suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        # Checked before the episode: without it imageio hands .mp4 to another plugin, which fails with a TypeError.
        raise ConfigError("writing MP4 needs imageio-ffmpeg: pip install 'spatial-intention-maps[video]' "
                          "(or imageio-ffmpeg), or write a .gif")  # fmt: skip
    config, policy, _ = load_policy(run_dir)
    cycles = min(max_steps, config.env.get("max_cycles") or max_steps)
    env = make_env(config, render_mode="rgb_array", max_cycles=cycles)
    rng = np.random.default_rng(seed)
    frames = []
    try:
        observations, infos = env.reset(seed=EVAL_SEED_OFFSET + seed)
        done, team = False, team_stats(next(iter(infos.values())))
        bar = tqdm(total=max_steps, disable=not progress, desc="recording", unit="step")
        while not done:
            agent = next(a for a, info in infos.items() if info["ready"])
            state = policy.acting_state(agent, observations[agent], infos[agent], ground_truth=False)
            q = policy.learner(agent).q_values(state[None])[0].cpu().numpy()
            action = policy.act(agent, observations[agent], infos[agent], config.eval_epsilon, rng,
                                ground_truth_intention=False)  # fmt: skip
            scene = env.render()
            panel = q_map_image(q, action, scene.shape[0])
            cv2.putText(panel, agent, (6, scene.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
            frames.append(np.concatenate([scene, panel], axis=1))
            observations, _, terminations, truncations, infos = env.step({agent: action})
            team = team_stats(next(iter(infos.values())))
            done = any(terminations.values()) or any(truncations.values())
            bar.update(1)
        bar.close()
    finally:
        env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".gif":
        imageio.mimsave(out, frames, duration=1000 / 8, loop=0)
    else:
        imageio.mimsave(out, frames, fps=8, plugin="FFMPEG")
    return dict(team)


def main(argv: list[str] | None = None) -> int:
    parser = CommandParser(prog="marl-enjoy", description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run folder written by marl-train")
    parser.add_argument("--out", type=Path, help="a .gif or .mp4 file (default: <run>/eval/episode.gif)")
    parser.add_argument("--seed", type=bounded_int(0), default=0, help="test episode seed offset")
    parser.add_argument(
        "--max-steps", type=bounded_int(1), default=400, help="cut the episode after this many decisions"
    )
    args = parser.parse_args(argv)
    out = args.out or args.run / "eval" / "episode.gif"
    try:
        stats = record_episode(args.run, out, args.seed, args.max_steps)
    except (ConfigError, CheckpointError, SimEnvError) as exc:
        return refuse(parser.prog, exc)
    print(f"wrote {out}: {stats['objects_gathered']} objects in {stats['simulated_ticks']} ticks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
