"""Checkpoints: weights, optimizer state, step and resolved config; an atomic `latest` pointer.

A checkpoint holds only tensors and plain Python values so that it loads with
`torch.load(weights_only=True)`: nothing in a checkpoint file can run code.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from muzero.config import ConfigError, RunConfig, from_dict, to_toml, tomllib

FORMAT_VERSION = 1
LATEST = "latest"


class CheckpointError(ValueError):
    """A checkpoint file is missing, damaged, or from an incompatible version."""


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_checkpoint(
    directory: str | Path,
    network: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None,
    step: int,
    config: RunConfig,
    observation_shape: tuple[int, ...],
    num_actions: int,
    update_latest: bool = True,
    target: dict | None = None,
    average: dict | None = None,
) -> Path:
    """Write `checkpoint-<step>.pt` atomically and (by default) point `latest` at it; `target`
    is the learner's theta^- (`Learner.target_state`) and `average` its averaged weights
    (`WeightAverage.state_dict`), where it has them."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"checkpoint-{step:08d}.pt"
    payload = {
        "format_version": FORMAT_VERSION,
        "step": int(step),
        "game": config.game.name,
        "observation_shape": list(observation_shape),
        "num_actions": int(num_actions),
        "config_toml": to_toml(config),
        "model": network.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
    }
    if target is not None:
        payload["target"] = target
    if average is not None:
        payload["average"] = average
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    if update_latest:
        _atomic_write_bytes(directory / LATEST, path.name.encode())
    return path


def latest_checkpoint(directory: str | Path) -> Path | None:
    """The checkpoint the `latest` pointer names, or None when there is none yet."""
    directory = Path(directory)
    try:
        name = (directory / LATEST).read_text().strip()
    except FileNotFoundError:
        return None
    path = directory / name
    return path if path.exists() else None


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint (weights only) and check its format; errors name the file and problem."""
    path = Path(path)
    if path.is_dir():
        found = latest_checkpoint(path) or latest_checkpoint(path / "checkpoints")
        if found is None:
            raise CheckpointError(f"{path}: a directory with no 'latest' checkpoint pointer")
        path = found
    elif path.name == LATEST and path.is_file():
        # The pointer file itself, as a user tab-completes it: load what it names.
        found = latest_checkpoint(path.parent)
        if found is None:
            raise CheckpointError(f"{path}: names a checkpoint that is not in {path.parent}")
        path = found
    if not path.exists():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, zipfile.BadZipFile, RuntimeError, EOFError, OSError) as e:
        raise CheckpointError(
            f"{path}: not a readable checkpoint ({type(e).__name__}: "
            f"{str(e).splitlines()[0] if str(e) else 'damaged'})"
        ) from None
    if not isinstance(payload, dict) or "format_version" not in payload:
        raise CheckpointError(f"{path}: not a muzero checkpoint (no format_version)")
    version = payload["format_version"]
    if version > FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format {version} is newer than this muzero reads "
            f"({FORMAT_VERSION}); upgrade muzero"
        )
    payload["path"] = str(path)
    return payload


def evaluation_state(payload: dict[str, Any], averaged: bool = True) -> dict[str, torch.Tensor]:
    """The weights to evaluate: the averaged ones where the checkpoint has them (and `averaged`),
    else the live weights that self-play used."""
    if averaged and payload.get("average"):
        return payload["average"]["model"]
    return payload["model"]


def checkpoint_config(payload: dict[str, Any]) -> RunConfig:
    """The resolved RunConfig stored in a checkpoint."""
    try:
        return from_dict(tomllib.loads(payload["config_toml"]), f"{payload.get('path')} (config)")
    except ConfigError as e:
        raise CheckpointError(str(e)) from None
