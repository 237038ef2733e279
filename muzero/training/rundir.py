"""The run directory: the one place the learner and the actor processes of a run share.

    config.toml           the resolved config of the run
    replay/*.mcap[.tmp]   game segments written by the actors (MCAP)
    checkpoints/          checkpoint-<step>.pt and the `latest` pointer
    learner.json          the learner's progress, which actors read to keep the training ratio
    metrics.jsonl         one JSON object per log line
    tensorboard/          TensorBoard events (when tensorboard is installed)
    STOP                  present: the learner stops at its next step

An actor reads `checkpoints/latest` and `learner.json` and writes games; the learner tails
`replay/` and writes checkpoints and `learner.json`.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from muzero import __version__
from muzero.config import ConfigError, RunConfig, TrainingConfig, load_config, to_toml
from muzero.replay.store import GameWriter


@dataclass
class RunPaths:
    """Where each part of a run lives."""

    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.toml"

    @property
    def replay(self) -> Path:
        return self.root / "replay"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.jsonl"

    @property
    def stop_file(self) -> Path:
        return self.root / "STOP"

    @property
    def learner_status(self) -> Path:
        return self.root / "learner.json"


def write_learner_status(paths: RunPaths, step: int, positions: int, games_seen: int) -> None:
    """Atomically publish the learner's progress, which actors read to keep the training ratio."""
    tmp = paths.learner_status.with_name(f"learner.json.tmp{os.getpid()}")
    tmp.write_text(
        json.dumps({"step": step, "positions": positions, "games": games_seen, "time": time.time()})
    )
    os.replace(tmp, paths.learner_status)


def read_learner_status(paths: RunPaths) -> dict | None:
    """The learner's last published progress, or None before it published any."""
    try:
        return json.loads(paths.learner_status.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


# Self-play may run ahead of the training ratio by the data for this many learner steps.
_RATIO_SLACK_STEPS = 100


def selfplay_should_wait(step: int, positions: int, training: TrainingConfig) -> bool:
    """Whether self-play pauses, from the learner's `step` and `positions` (learner.json): while
    the learner already holds data for `_RATIO_SLACK_STEPS` steps more than it has taken."""
    t = training
    return t.train_ratio > 0 and (
        (positions - t.min_replay_positions) * t.train_ratio > step + _RATIO_SLACK_STEPS
    )


def stop_requested(paths: RunPaths) -> bool:
    """Whether someone asked the run to stop by creating its STOP file."""
    return paths.stop_file.exists()


def code_version() -> str:
    """The package version plus the git commit of the source tree, when there is one."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{__version__}+{commit}" if commit else __version__


def store_metadata(config: RunConfig) -> dict[str, str]:
    """The metadata every replay segment of the run carries: config, code version, game."""
    return {"config": to_toml(config), "code_version": code_version(), "game": config.game.name}


def make_game_writer(config: RunConfig, paths: RunPaths, actor: str) -> GameWriter:
    """The segment writer of `actor` in the run's replay store."""
    return GameWriter(
        paths.replay,
        actor,
        store_metadata(config),
        games_per_segment=config.selfplay.games_per_segment,
        step_records=config.selfplay.step_records,
        images={"auto": None, "on": True, "off": False}[config.selfplay.images],
    )


def default_run_dir(config: RunConfig) -> Path:
    """runs/<config name>-<date-time>."""
    return Path("runs") / f"{config.name}-{datetime.now():%Y%m%d-%H%M%S}"


def prepare_run(config: RunConfig, run_dir: Path | None) -> RunPaths:
    """Create a new run directory with its resolved config; refuse to overwrite an existing run."""
    paths = RunPaths(Path(run_dir) if run_dir else default_run_dir(config))
    if paths.config.exists():
        raise ConfigError(
            f"{paths.root}: already holds a run; use --resume {paths.root} to "
            "continue it, or choose another --run-dir"
        )
    for d in (paths.root, paths.replay, paths.checkpoints):
        d.mkdir(parents=True, exist_ok=True)
    paths.config.write_text(to_toml(config))
    return paths


def resume_run(run_dir: Path, overrides: list[str] = ()) -> tuple[RunConfig, RunPaths]:
    """Load the config of an existing run (with optional overrides, e.g. more training steps)."""
    paths = RunPaths(Path(run_dir))
    if not paths.config.exists():
        raise ConfigError(f"{paths.root}: not a run directory (no config.toml)")
    config = load_config(paths.config, overrides)
    return config, paths
