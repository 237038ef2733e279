"""Tiny tic-tac-toe checkpoints for the evaluation tests."""

from pathlib import Path

import torch

from muzero.checkpoint import save_checkpoint
from muzero.config import load_config
from muzero.networks import MuZeroNetwork

CONFIG = Path(__file__).parents[2] / "configs" / "tictactoe.toml"
TINY = ["network.hidden_size=16", "network.num_layers=1", "search.num_simulations=8"]


def write_checkpoint(directory: Path, step: int, seed: int = 0, extra=()) -> Path:
    config = load_config(CONFIG, [*TINY, *extra])
    torch.manual_seed(seed)
    net = MuZeroNetwork((2, 3, 3), 9, config.network)
    return save_checkpoint(directory, net, None, step, config, (2, 3, 3), 9)
