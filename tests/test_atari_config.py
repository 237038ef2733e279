"""configs/atari_paper.toml holds the paper's Atari hyperparameters exactly (FIDELITY.md)."""

from pathlib import Path

import pytest
import torch

from muzero.config import load_config
from muzero.networks import MuZeroNetwork

PAPER = Path(__file__).parent.parent / "configs" / "atari_paper.toml"

# (config key, value, FIDELITY item)
FIDELITY = [
    ("game.discount", 0.997, "4.2"),
    ("game.max_moves", 27_000, "1.9"),
    ("game.stack_frames", 32, "1.5"),
    ("game.frame_skip", 4, "3.10"),
    ("game.frame_size", 96, "1.5"),
    ("game.grayscale", False, "1.5"),
    ("game.eval_noop_max", 30, "9.9"),
    ("network.backbone", "atari", "1.6"),
    ("network.downsample_channels", 128, "1.6"),
    ("network.downsample_blocks", (2, 3, 3), "1.6"),
    ("network.channels", 256, "1.3"),
    ("network.num_blocks", 16, "1.3"),
    ("network.value_head", "categorical", "2.3"),
    ("network.reward_head", "categorical", "2.3"),
    ("network.support_size", 300, "2.3"),
    ("network.transform_epsilon", 0.001, "2.1"),
    ("search.algorithm", "puct", "3.1"),
    ("search.num_simulations", 50, "3.10"),
    ("search.pb_c_init", 1.25, "3.1"),
    ("search.pb_c_base", 19652.0, "3.1"),
    ("search.root_dirichlet_alpha", 0.25, "3.9"),
    ("search.root_exploration_fraction", 0.25, "3.9"),
    ("search.known_bounds", None, "3.4"),
    ("selfplay.temperature_schedule", ((0, 1.0), (500_000, 0.5), (750_000, 0.25)), "3.13"),
    ("selfplay.sequence_length", 200, "4.12"),
    ("selfplay.num_actors", 350, "4.14"),
    ("replay.capacity", 125_000 * 200, "4.12"),
    ("replay.td_steps", 10, "4.2"),
    ("replay.prioritized", True, "4.13"),
    ("replay.priority_alpha", 1.0, "4.13"),
    ("replay.priority_beta", 1.0, "4.13"),
    ("training.num_unroll_steps", 5, "4.1"),
    ("training.batch_size", 1024, "4.9"),
    ("training.training_steps", 1_000_000, "4.10"),
    ("training.optimizer", "sgd", "4.10"),
    ("training.momentum", 0.9, "4.10"),
    ("training.learning_rate", 0.05, "4.10"),
    ("training.lr_decay_rate", 0.1, "4.10"),
    ("training.lr_decay_steps", 350_000, "4.10"),
    ("training.weight_decay", 1e-4, "4.5"),
    ("training.checkpoint_interval", 1000, "4.10"),
    ("training.train_ratio", 0.0, "4.14"),
]


@pytest.mark.parametrize("key, value, item", FIDELITY, ids=[f"{k}({i})" for k, _, i in FIDELITY])
def test_atari_paper_config_matches_fidelity(key, value, item):
    node = load_config(PAPER)
    for part in key.split("."):
        node = getattr(node, part)
    assert node == value, f"{key} = {node!r}, FIDELITY {item} says {value!r}"


def test_atari_network_downsamples_to_6x6():
    """The paper's representation on 96x96 inputs (FIDELITY 1.6), at a tiny width."""
    config = load_config(
        PAPER, ["network.channels=8", "network.downsample_channels=4", "network.num_blocks=1"]
    ).network
    net = MuZeroNetwork((128, 96, 96), 18, config).eval()
    out = net.initial_inference(torch.zeros(2, 128, 96, 96, dtype=torch.uint8))
    assert out.hidden.shape == (2, 8, 6, 6)
    assert out.value_logits.shape == (2, 601) and out.policy_logits.shape == (2, 18)
    step = net.recurrent_inference(out.hidden, torch.tensor([0, 17]))
    assert step.hidden.shape == (2, 8, 6, 6) and step.reward_logits.shape == (2, 601)
    down = net.repr_net[0].net
    sizes = []
    x = torch.zeros(1, 128, 96, 96)
    for layer in down:
        x = layer(x)
        sizes.append(x.shape[-1])
    assert sorted(set(sizes), reverse=True) == [48, 24, 12, 6]
