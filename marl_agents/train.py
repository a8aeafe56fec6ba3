"""marl-train: independent double DQN on a paper experiment (marl-train <experiment> [key=value ...]).

    marl-train rescue_1-small_empty-base network=fast
    marl-train lifting_4-small_divider-ours network=fast num_workers=2 --run-dir runs/my_run
    marl-train --resume runs/my_run
    marl-train lifting_4-small_empty-ours network=smooth --keep-to kept/lifting_4   # also keep a few-MB state there
    marl-train --resume-kept kept/lifting_4 --run-dir runs/again    # on a fresh machine: rebuild from the kept state
    marl-train lifting_4-small_empty-ours numerics=portable   # the same numbers on every x86-64 CPU model

The paper's schedule comes from the experiment name; any config key can be overridden as key=value (values are
read as YAML; env keywords as env.<name>=...). Ctrl-C saves a checkpoint and stops; --resume continues exactly.
Every checkpoint also writes the run's kept state (``kept_state.pt``, a few MB, without the replay buffers) into the
run folder and into --keep-to: --resume-kept continues from it alone, exactly, by re-simulating the logged decisions
into the replay buffers (``marl_agents.kept_state``).
The loop is ``marl_agents.trainer.Trainer``. This module imports PyTorch only once a run starts, so --help is
instant.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from marl_agents.checkpoint import CheckpointError
from marl_agents.config import ConfigError, config_keys_help, from_dict, load_config, parse_overrides, train_config
from marl_agents.numerics import portable_active, restart_portable
from sim_env.cli import CommandParser, refuse

INTERRUPTED = 130  # the shell's status for a command stopped by SIGINT


def default_run_dir(experiment: str) -> Path:
    import time

    return Path("runs") / f"{experiment}-{time.strftime('%Y%m%d-%H%M%S')}"


def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(prog="marl-train", description=__doc__.split("\n\n")[0],
                                     epilog=config_keys_help(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("experiment", nargs="?", help="a paper experiment name, e.g. rescue_1-small_empty-base")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value (env keywords as env.<name>=...)")
    parser.add_argument("--run-dir", type=Path, help="where to write the run (default: runs/<experiment>-<time>)")
    parser.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue the run in RUN_DIR")
    parser.add_argument(
        "--keep-to",
        type=Path,
        metavar="DIR",
        help="also write the kept state (kept_state.pt, claim.json) to DIR at every checkpoint",
    )
    parser.add_argument(
        "--resume-kept",
        type=Path,
        metavar="DIR",
        help="continue the run kept in DIR (kept_state.pt) in a fresh --run-dir, rebuilding buffers",
    )
    parser.add_argument(
        "--take-over",
        action="store_true",
        help="with --resume-kept: take a run that another machine claimed (only when that one is gone)",
    )
    parser.add_argument(
        "--other-commit",
        action="store_true",
        help="with --resume-kept: continue a kept state written by another commit with this one's code (the run's "
        "lineage records each segment's commit; the result is then not one commit's)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _requested_numerics(args: argparse.Namespace) -> str:
    """The ``numerics`` of the run this command trains: the given config's, or the one it resumes."""
    if args.resume is not None:
        return load_config(Path(args.resume) / "config.yaml").numerics
    if args.resume_kept is not None:
        from marl_agents.checkpoint import load_checked

        return from_dict(load_checked(Path(args.resume_kept) / "kept_state.pt", kind="kept")["config"]).numerics
    if args.experiment is None:
        return "native"
    return train_config(args.experiment, **parse_overrides(args.overrides)).numerics


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if _requested_numerics(args) == "portable" and not portable_active():
            restart_portable(sys.argv[1:] if argv is None else argv)  # the pins must be there before numpy loads
    except (ConfigError, CheckpointError) as exc:
        return refuse("marl-train", exc)
    from marl_agents.trainer import Trainer, TrainingInterrupted  # PyTorch from here on

    try:
        if args.resume is not None and args.resume_kept is not None:
            raise ConfigError("give --resume RUN_DIR or --resume-kept DIR, not both")
        if args.resume is not None:
            trainer = Trainer.resume(args.resume, progress=not args.no_progress, keep_to=args.keep_to,
                                     take_over=args.take_over)  # fmt: skip
        elif args.resume_kept is not None:
            if args.run_dir is None:
                raise ConfigError("--resume-kept needs --run-dir: the fresh folder the run continues in")
            trainer = Trainer.resume_from_kept(args.resume_kept, args.run_dir, take_over=args.take_over,
                                               other_commit=args.other_commit,
                                               progress=not args.no_progress,
                                               keep_to=args.keep_to or args.resume_kept)  # fmt: skip
            report = trainer.rebuild_report
            print(
                f"marl-train: rebuilt {report.transitions} transitions from {report.decisions_replayed} decisions "
                f"in {report.seconds:.1f} s (differing from the recorded: {report.differing}"
                + (
                    ""
                    if report.same_platform
                    else f"; partly simulated on another platform, {report.realigned} episodes realigned to the log"
                )
                + ")",
                file=sys.stderr,
            )
        else:
            if args.experiment is None:
                raise ConfigError("give an experiment name (see sim_env.experiments()) or --resume RUN_DIR")
            config = train_config(args.experiment, **parse_overrides(args.overrides))
            trainer = Trainer(config, args.run_dir or default_run_dir(config.experiment),
                              progress=not args.no_progress, keep_to=args.keep_to)  # fmt: skip
    except (ConfigError, CheckpointError) as exc:
        return refuse("marl-train", exc)
    try:
        final = trainer.train()
    except TrainingInterrupted as stop:
        print(f"marl-train: {stop}; continue with: marl-train --resume {trainer.run_dir}", file=sys.stderr)
        return INTERRUPTED
    except KeyboardInterrupt:  # a second Ctrl-C while the checkpoint was being written
        print(f"marl-train: interrupted; the last complete checkpoint is in {trainer.run_dir}", file=sys.stderr)
        return INTERRUPTED
    finally:
        trainer.close()
    print(f"trained {trainer.config.experiment} for {trainer.step} decisions; policy: {final}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
