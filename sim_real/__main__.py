"""``python -m sim_real``: run a trained policy on real robots (or on the loopback team), print marker sheets,
calibrate a camera.

    python -m sim_real --run runs/my_run --loopback            # the whole pipeline, no hardware
    python -m sim_real --run runs/my_run --config real.yaml    # on the robots of the config
    python -m sim_real --config real.yaml --sheet markers.pdf  # the markers to print
    python -m sim_real --calibrate board1.png board2.png board3.png --out intrinsics.yaml
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from sim_env.cli import CommandParser, bounded_int, refuse
from sim_env.errors import SimEnvError


def run_policy(run_dir: Path, config_path: Path | None, episodes: int, max_steps: int, seed: int) -> list[dict]:
    """Play ``episodes`` episodes of the run's latest policy on the mirror; each episode's gathered objects and
    real seconds."""
    import numpy as np

    from marl_agents.evaluate import load_policy
    from marl_agents.trainer import make_env
    from sim_real.config import hardware_team, load_real_config
    from sim_real.loopback import loopback_team
    from sim_real.mirror import TICKS_PER_SECOND, MirrorEnv

    train_config, policy, _ = load_policy(run_dir)
    from sim_env.layouts import LAYOUTS

    probe = make_env(train_config)
    env_config = dataclasses.replace(probe.config, max_cycles=max_steps)
    agents = list(probe.possible_agents)
    probe.close()
    layout = LAYOUTS[env_config.layout](np.random.default_rng(seed), True)
    room = (layout.room_length, layout.room_width)
    results = []
    rng = np.random.default_rng(seed)
    for episode in range(episodes):
        if config_path is None:
            team, _ = loopback_team(env_config, seed=seed + episode)
        else:
            real = load_real_config(config_path, room)
            if real.experiment is not None and real.experiment != train_config.experiment:
                raise SimEnvError(f"{config_path} is for {real.experiment!r}; the run is {train_config.experiment!r}")
            team = hardware_team(real, agents)
        env = MirrorEnv(env_config, team)
        try:
            observations, infos = env.reset(seed=seed + episode)
            done, steps = False, 0
            while not done and steps < max_steps:
                agent = next(a for a, info in infos.items() if info["ready"])
                action = policy.act(agent, observations[agent], infos[agent], train_config.eval_epsilon, rng,
                                    ground_truth_intention=False)  # fmt: skip
                observations, _, terminations, truncations, infos = env.step({agent: action})
                done = any(terminations.values()) or any(truncations.values())
                steps += 1
            team_info = next(iter(infos.values()))
            results.append({"objects": int(team_info["team_objects_gathered"]),
                            "seconds": team_info["team_simulated_ticks"] / TICKS_PER_SECOND, "decisions": steps,
                            "events": list(env.events)})  # fmt: skip
        except KeyboardInterrupt:
            env.safety.emergency_stop("Ctrl-C")  # every robot stops before anything else happens
            raise
        finally:
            env.close()
    return results


def main(argv: list[str] | None = None) -> int:
    parser = CommandParser(prog="python -m sim_real", description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, help="a run folder written by marl-train: its policy acts")
    parser.add_argument("--config", type=Path, help="the real-robot config (YAML): cameras, markers, robots")
    parser.add_argument("--loopback", action="store_true", help="run on the loopback team instead of hardware")
    parser.add_argument("--episodes", type=bounded_int(1), default=1, help="episodes to run")
    parser.add_argument("--max-steps", type=bounded_int(1), default=400, help="decisions per episode at most")
    parser.add_argument("--seed", type=bounded_int(0), default=0, help="episode seed (the layout's offsets)")
    parser.add_argument("--sheet", type=Path, help="write the config's markers to this .png or .pdf")
    parser.add_argument("--layout", default="small_empty", help="the room the --sheet config is for")
    parser.add_argument("--calibrate", type=Path, nargs="+", help="ChArUco board images to calibrate a camera from")
    parser.add_argument("--out", type=Path, help="where --calibrate writes the intrinsics (YAML)")
    args = parser.parse_args(argv)
    try:
        if args.calibrate:
            return _calibrate(parser, args)
        if args.sheet is not None:
            return _sheet(parser, args)
        if args.run is None:
            parser.error("give --run (with --config or --loopback), --sheet or --calibrate")
        if args.loopback == (args.config is not None):
            parser.error("give exactly one of --config (hardware) and --loopback")
        results = run_policy(args.run, None if args.loopback else args.config, args.episodes, args.max_steps,
                             args.seed)  # fmt: skip
    except SimEnvError as exc:
        return refuse(parser.prog, exc)
    except Exception as exc:
        # The learner's own errors (a missing or mismatched run) are bad input too; marl_agents is imported only
        # when a run is given, so it is looked up here rather than imported at the top.
        learner_errors = sys.modules.get("marl_agents.errors")
        if learner_errors is not None and isinstance(exc, learner_errors.MarlAgentsError):
            return refuse(parser.prog, exc)
        raise
    for i, r in enumerate(results):
        print(f"episode {i}: {r['objects']} objects in {r['seconds']:.1f} s ({r['decisions']} decisions)")
    return 0


def _sheet(parser, args) -> int:
    import numpy as np

    from sim_env.layouts import LAYOUTS
    from sim_real.config import load_real_config
    from sim_real.sheet import write_sheet

    if args.config is None:
        parser.error("--sheet needs --config (the marker ids to print)")
    layout = LAYOUTS[args.layout](np.random.default_rng(0), True)
    config = load_real_config(args.config, (layout.room_length, layout.room_width))
    for path in write_sheet(config.markers, args.sheet):
        print(f"wrote {path}")
    return 0


def _calibrate(parser, args) -> int:
    import cv2
    import yaml

    from sim_real.calibration import calibrate_intrinsics

    if args.out is None:
        parser.error("--calibrate needs --out (a YAML file for the intrinsics)")
    images = []
    for path in args.calibrate:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            parser.error(f"cannot read image {path}")
        images.append(image)
    intrinsics, rms = calibrate_intrinsics(images)
    args.out.write_text(yaml.safe_dump({"intrinsics": intrinsics.to_dict(), "rms_pixels": rms}))
    print(f"wrote {args.out}: RMS reprojection error {rms:.3f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
