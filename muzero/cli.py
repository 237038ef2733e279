"""The `muzero` command line: `muzero train CONFIG [options]`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from muzero.checkpoint import CheckpointError
from muzero.config import ConfigError, load_config


def _train(args: argparse.Namespace) -> int:
    from muzero.train import run_training  # heavy imports only when training

    overrides = list(args.set or [])
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.resume is not None:
        if args.config is not None:
            raise ConfigError("give either CONFIG or --resume RUN_DIR, not both")
        run_training(None, sync=args.sync, resume=Path(args.resume), overrides=overrides)
        return 0
    if args.config is None:
        raise ConfigError("missing CONFIG: e.g. `muzero train configs/tictactoe.toml`")
    config = load_config(args.config, overrides)
    run_training(config, run_dir=args.run_dir, sync=args.sync)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="muzero", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    train = sub.add_parser("train", help="train an agent from a TOML config")
    train.add_argument("config", nargs="?", help="a config file, e.g. configs/tictactoe.toml")
    train.add_argument(
        "--run-dir",
        type=Path,
        default=None,
        help="where the run lives (default runs/<config name>-<date-time>)",
    )
    train.add_argument(
        "--sync",
        action="store_true",
        help="self-play and training in turns in one process (reproducible)",
    )
    train.add_argument(
        "--resume", metavar="RUN_DIR", default=None, help="continue a stopped or killed run"
    )
    train.add_argument("--seed", type=int, default=None, help="override the config's seed")
    train.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set search.num_simulations=50",
    )
    train.set_defaults(func=_train)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; errors in user input print one line and exit with status 2."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, CheckpointError) as e:
        print(f"muzero: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
