"""`muzero train CONFIG` and `muzero train --resume RUN_DIR`: start or continue a training run;
`muzero train CONFIG --offline STORE ...` trains on a fixed dataset (MuZero Unplugged)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from muzero.config import ConfigError, RunConfig, load_config, tomllib

# What --offline sets unless the config file or a --set names the key: every sample's policy
# target comes from a fresh search, as MuZero Unplugged reanalyses its whole dataset.
OFFLINE_DEFAULTS = {"replay.reanalyse_fraction": "1.0"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `muzero train` arguments."""
    parser.add_argument("config", nargs="?", help="a config file, e.g. configs/tictactoe.toml")
    parser.add_argument(
        "--run-dir",
        type=Path,
        default=None,
        help="where the run lives (default runs/<config name>-<date-time>)",
    )
    parser.add_argument(
        "--sync",
        action="store_true",
        help="self-play and training in turns in one process (reproducible)",
    )
    parser.add_argument(
        "--resume", metavar="RUN_DIR", default=None, help="continue a stopped or killed run"
    )
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: actor processes on this machine (default); ray: Ray actors on a cluster "
        "(pip install -e '.[ray]'; docs/distributed.md)",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="with --backend ray: the cluster to join, e.g. auto or HOST:6379 (default: start "
        "one on this machine)",
    )
    parser.add_argument(
        "--offline",
        nargs="+",
        metavar="STORE",
        default=None,
        help="train on these stores only (run directories, folders of .mcap files or .mcap "
        "files): no self-play, unless replay.offline_fraction < 1 mixes it in; sets "
        "replay.reanalyse_fraction = 1 unless the config sets it",
    )
    parser.add_argument("--seed", type=int, default=None, help="override the config's seed")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set search.num_simulations=50",
    )


def run(args: argparse.Namespace) -> int:
    """Run `muzero train`: a new run from CONFIG, or the run in --resume, until its last step."""
    where = {"backend": args.backend, "address": args.address}
    overrides = list(args.set or [])
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.resume is not None:
        if args.config is not None:
            raise ConfigError("give either CONFIG or --resume RUN_DIR, not both")
        if args.offline:
            raise ConfigError(
                "--offline starts a run on its stores; an offline run resumes with --resume "
                "RUN_DIR alone and keeps its dataset"
            )
        return _train(None, sync=args.sync, resume=Path(args.resume), overrides=overrides, **where)
    if args.config is None:
        raise ConfigError("missing CONFIG: e.g. `muzero train configs/tictactoe.toml`")
    if args.offline:
        for key, value in OFFLINE_DEFAULTS.items():
            if not _sets_key(args.config, overrides, key):
                print(f"offline: {key} = {value} (set it to choose)", file=sys.stderr)
                overrides.insert(0, f"{key}={value}")
    config = load_config(args.config, overrides)
    return _train(config, run_dir=args.run_dir, sync=args.sync, offline=args.offline or (), **where)


def _sets_key(path: str, overrides: list[str], key: str) -> bool:
    """Whether the config file at `path` or one of the --set `overrides` sets `key`."""
    if any(text.split("=", 1)[0].strip() == key for text in overrides):
        return True
    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return False  # load_config names what is wrong with the file
    *sections, name = key.split(".")
    for section in sections:
        data = data.get(section, {})
        if not isinstance(data, dict):
            return False
    return name in data


def _train(config: RunConfig | None, **options: Any) -> int:
    """run_training; a Ray learner that died ends the command with its message and status 1."""
    # Torch and the games load here, not at import, so that `muzero --help` starts fast.
    from muzero.training.run import run_training

    try:
        run_training(config, **options)
    except RuntimeError as e:
        # Looked up, not imported: only a Ray run imports Ray and can raise LearnerDied.
        ray_backend = sys.modules.get("muzero.distributed.ray_backend")
        if ray_backend is None or not isinstance(e, ray_backend.LearnerDied):
            raise
        print(f"muzero: {e}", file=sys.stderr)
        return 1
    return 0
