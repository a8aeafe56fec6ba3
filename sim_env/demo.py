"""The README's main job until the learner lands: one seeded random-action episode, saved as a GIF with statistics.

Each robot sees through its own camera and gets the others' intentions as a spatial intention map (the paper's
method); the GIF shows the scene with every robot's intended path, observation.png one agent's channels.

python -m sim_env.demo --team lifting_4 --layout small_empty --seed 0
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import sim_env
from sim_env.cli import CommandParser, bounded_int, refuse
from sim_env.config import parse_team
from sim_env.errors import SimEnvError
from sim_env.infos import team_stats
from sim_env.rendering import observation_image
from sim_env.tasks.task import task_for_team


def run_episode(team: str, layout: str, task: str, seed: int, max_steps: int, frame_every: int,
                intention: str = "ramp"):  # fmt: skip
    """Run one episode with uniformly random actions; returns (frames, statistics)."""
    try:
        from tqdm import tqdm
    except ImportError:  # progress is a nicety; the job still runs without it
        tqdm = None
    env = sim_env.parallel_env(team=team, layout=layout, task=task, intention=intention, render_mode="rgb_array",
                               max_cycles=max_steps)  # fmt: skip
    observations, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    frames = [env.render()]
    picture = None
    returns = dict.fromkeys(env.possible_agents, 0.0)
    bar = tqdm(total=max_steps, unit="decision", desc=f"{team} {layout}") if tqdm else None
    steps = 0
    infos = {}
    while env.agents:
        actions = {a: int(rng.integers(env.action_space(a).n)) for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        ready = [a for a in env.agents if infos[a]["ready"]]
        if ready and steps == max_steps // 2:  # one agent's view mid-episode, channel by channel
            picture = observation_image(observations[ready[0]], env.channel_names(ready[0]))
        for a, r in rewards.items():
            returns[a] += r
        steps += 1
        if steps % frame_every == 0 or not env.agents:
            frames.append(env.render())
        if bar is not None:
            team_info = team_stats(next(iter(infos.values())))
            bar.set_postfix(objects=team_info["objects_gathered"], ticks=team_info["simulated_ticks"])
            bar.update(1)
    if bar is not None:
        bar.close()
    final = team_stats(next(iter(infos.values())))
    stats = {
        "team": team,
        "layout": layout,
        "task": task,
        "seed": seed,
        "decisions": steps,
        "ended_by": "all objects removed" if any(terminations.values()) else "truncation",
        **final,
        "returns": {a: round(v, 4) for a, v in returns.items()},
    }
    env.close()
    return frames, stats, picture


def main(argv: list[str] | None = None) -> int:
    parser = CommandParser(
        prog="sim-env-demo", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--team", default="lifting_4", help="robot team, e.g. lifting_4 or lifting_2_throwing_2")
    parser.add_argument("--intention", default="ramp", choices=sim_env.INTENTIONS, help="intention map encoding")
    parser.add_argument("--layout", default="small_empty", choices=sim_env.LAYOUTS.names())
    parser.add_argument("--task", default=None, choices=sim_env.TASKS, help="default: rescue for rescue teams")
    parser.add_argument("--seed", type=bounded_int(0), default=0)
    parser.add_argument(
        "--max-steps", type=bounded_int(1), default=200, help="decision events before the episode is cut"
    )
    parser.add_argument("--frame-every", type=bounded_int(1), default=1, help="keep one frame every N decisions")
    parser.add_argument("--output", type=Path, default=Path("outputs/demo"))
    args = parser.parse_args(argv)
    try:
        task = args.task or task_for_team(n for n, _ in parse_team(args.team))
        frames, stats, picture = run_episode(args.team, args.layout, task, args.seed, args.max_steps,
                                             args.frame_every, args.intention)  # fmt: skip
    except SimEnvError as exc:
        return refuse(parser.prog, exc)
    args.output.mkdir(parents=True, exist_ok=True)
    gif = args.output / "episode.gif"
    try:
        import imageio.v3 as iio
    except ImportError as e:
        raise SystemExit("writing the GIF needs imageio: pip install 'spatial-intention-maps[viz]'") from e
    iio.imwrite(gif, np.stack(frames), duration=125, loop=0)
    if picture is not None:
        iio.imwrite(args.output / "observation.png", picture)
    (args.output / "stats.json").write_text(json.dumps(stats, indent=2))
    width = max(len(k) for k in stats)
    for key, value in stats.items():
        print(f"{key:<{width}}  {value}")
    extra = f", {args.output / 'observation.png'}" if picture is not None else ""
    print(f"wrote {gif} ({len(frames)} frames){extra} and {args.output / 'stats.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
