"""configs/board_paper.toml is the paper's board-game set-up, for Go: every key is the paper's
value (FIDELITY), a deviation or choice written down in docs/fidelity.md, or one that nothing in
this set-up reads. Too big to train on a CPU; it loads, and its network builds."""

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from muzero.config import load_config
from muzero.environment import build_network
from muzero.networks.network import ResidualBlock
from muzero.replay.buffer import ReplayBuffer
from muzero.replay.records import GameRecord
from tests.test_atari_config import (
    GUMBEL_KEYS,
    MACHINE,
    SUCCESSOR_DEFAULTS,
    check_every_key,
    check_value,
    deviation_text,
)

BOARD = Path(__file__).parent.parent / "configs" / "board_paper.toml"

# (config key, the paper's value for Go, FIDELITY item)
FIDELITY = [
    ("game.discount", 1.0, "4.2"),
    ("network.backbone", "resnet", "1.3"),
    ("network.channels", 256, "1.3"),
    ("network.num_blocks", 16, "1.3"),
    ("network.value_head", "scalar", "2.6"),
    ("network.projection_size", 0, "E1"),
    ("network.termination_head", False, "1.10"),
    ("search.algorithm", "puct", "3.1"),
    ("search.num_simulations", 800, "3.10"),
    ("search.pb_c_init", 1.25, "3.1"),
    ("search.pb_c_base", 19652.0, "3.1"),
    ("search.root_dirichlet_alpha", 0.03, "3.9"),
    ("search.root_exploration_fraction", 0.25, "3.9"),
    ("search.known_bounds_min", -1.0, "2.6"),
    ("search.known_bounds_max", 1.0, "2.6"),
    ("search.unvisited_value", "minimum", "3.5"),
    ("selfplay.num_actors", 3000, "4.14"),
    ("selfplay.temperature_moves", 30, "3.13"),
    ("selfplay.temperature_schedule", (), "3.13"),
    ("selfplay.add_noise", True, "3.9"),
    ("selfplay.random_move_probability", 0.0, "4.2"),
    ("selfplay.policy_target_smoothing", 0.0, "3.12"),
    ("selfplay.sequence_length", 0, "4.12"),
    ("replay.capacity", 1_000_000, "4.12"),
    ("replay.capacity_unit", "records", "4.12"),
    ("replay.td_steps", 0, "4.2"),
    ("replay.value_bootstrap", "search", "4.2"),
    ("replay.prioritized", False, "4.13"),
    ("replay.absorbing_targets", "first", "4.8"),
    ("training.num_unroll_steps", 5, "4.1"),
    ("training.batch_size", 2048, "4.9"),
    ("training.training_steps", 1_000_000, "4.10"),
    ("training.optimizer", "sgd", "4.10"),
    ("training.momentum", 0.9, "4.10"),
    ("training.learning_rate", 0.01, "4.10"),
    ("training.lr_decay_rate", 0.1, "4.10"),
    ("training.lr_decay_steps", 400_000, "4.10"),
    ("training.lr_warmup_steps", 0, "4.10"),
    ("training.max_grad_norm", 0.0, "4.10"),
    ("training.weight_decay", 1e-4, "4.5"),
    ("training.value_loss_weight", 1.0, "4.4"),
    ("training.policy_loss_weight", 1.0, "4.4"),
    ("training.recurrent_loss_scale", 0.0, "4.6"),
    ("training.consistency_loss_weight", 0.0, "E1"),
    ("training.checkpoint_interval", 1000, "4.10"),
    ("training.train_ratio", 0.0, "4.14"),
]

# (config key, value, FIDELITY item): the item's Deviation or Decision names the key.
DEVIATIONS = [
    ("seed", 0, "9.11"),
    ("game.name", "go", "1.9"),
    ("game.max_moves", 0, "1.9"),
    ("game.stack_frames", 1, "1.8"),
    ("network.action_encoding", "onehot", "1.7"),
    ("network.head_channels", 2, "1.4"),
    ("network.hidden_size", 256, "1.4"),
    ("network.reward_head", "scalar", "2.6"),
    ("selfplay.games_per_actor", 64, "4.14"),
    ("selfplay.checkpoint_poll_seconds", 1.0, "9.11"),
    ("selfplay.games_per_segment", 2000, "9.11"),
    ("selfplay.step_records", "light", "9.11"),
    ("selfplay.images", "auto", "9.11"),
    ("replay.sampling", "game", "4.13"),
    ("training.reward_loss_weight", 1.0, "2.6"),
    ("training.recurrent_loss_divisor", "actions", "4.6"),
    ("training.ema_decay", 0.0, "9.11"),
    ("training.min_replay_positions", 1000, "9.11"),
    ("training.log_interval_seconds", 5.0, "9.11"),
    ("evaluation.games", 0, "9.11"),
]

ALE_KEYS = (
    "sticky_action_prob", "frame_skip", "max_pool", "frame_size", "grayscale",
    "life_loss_terminal", "eval_noop_max",
)  # fmt: skip
_UNIFORM = "prioritized replay only"
_OFF = "in-training evaluation is off (evaluation.games = 0)"

# Keys the file leaves to their defaults: where the run's processes go (the machine's, set with
# --set), and what nothing in this set-up reads. "section.*" stands for a whole section.
LEFT_OUT = {
    **MACHINE,
    "name": "the file's stem names the run",
    **{f"game.{key}": "ALE games only" for key in ALE_KEYS},
    "network.num_layers": "MLP backbones only",
    "network.dynamics_output": "MLP backbones only (a residual g takes 'shared')",
    "network.downsample_channels": "the atari backbone only",
    "network.downsample_blocks": "the atari backbone only",
    "network.support_size": "categorical heads only",
    "network.support_step": "categorical heads only",
    "network.transform_epsilon": "categorical heads only",
    "network.predictor_hidden_size": "the projector's, and there is none",
    **{f"search.{key}": "Gumbel MuZero only" for key in GUMBEL_KEYS},
    **SUCCESSOR_DEFAULTS,
    "replay.priority_alpha": _UNIFORM,
    "replay.priority_beta": _UNIFORM,
    "replay.priority_beta_anneal_steps": _UNIFORM,
    "replay.priority_beta_final": _UNIFORM,
    "replay.priority_source": _UNIFORM,
    "replay.augment_symmetries": "the Go adapter declares no symmetries",
    "training.termination_loss_weight": "no termination head",
    "training.termination_pos_weight": "no termination head",
    "training.target_update_interval": "no target network (replay.value_bootstrap = 'search')",
    "evaluation.opponent": _OFF,
    "evaluation.interval_steps": _OFF,
    "evaluation.num_simulations": _OFF,
    "evaluation.max_moves": _OFF,
}


@pytest.mark.parametrize("key, value, item", FIDELITY, ids=[f"{k}({i})" for k, _, i in FIDELITY])
def test_board_paper_config_matches_fidelity(key, value, item):
    check_value(BOARD, key, value, f"FIDELITY {item} says")


@pytest.mark.parametrize(
    "key, value, item", DEVIATIONS, ids=[f"{k}({i})" for k, _, i in DEVIATIONS]
)
def test_board_paper_deviations_are_written_down(key, value, item):
    check_value(BOARD, key, value, "the documented deviation is")
    assert re.search(rf"`{re.escape(key)}\b", deviation_text(item)), (
        f"docs/fidelity.md {item} has no Deviation or Decision that names `{key}`"
    )


def test_board_paper_config_checks_every_key():
    check_every_key(BOARD, FIDELITY, DEVIATIONS, LEFT_OUT)


def test_board_paper_network_builds_at_full_size():
    """16 blocks of 3x3 convolutions over 256 planes in h and in g (FIDELITY 1.3), a scalar
    value, and one policy logit per move of 9x9 Go (81 points and pass)."""
    config = load_config(BOARD)
    network, probe = build_network(config)
    assert probe.num_actions == 82 and probe.observation_shape == (17, 9, 9)
    for tower in (network.repr_net, network.dyn_net):
        blocks = [m for m in tower if isinstance(m, ResidualBlock)]
        assert len(blocks) == 16
        assert all(b.conv1.weight.shape == (256, 256, 3, 3) for b in blocks)
    network.eval()
    with torch.no_grad():
        out = network.initial_inference(torch.as_tensor(probe.observation()))
        step = network.recurrent_inference(out.hidden, torch.tensor([81]))
    assert out.hidden.shape == (1, 256, 9, 9) and out.policy_logits.shape == (1, 82)
    assert out.value_logits.shape == (1, 1) and step.reward_logits.shape == (1, 1)
    assert -1.0 <= float(out.value) <= 1.0


def whole_game(length: int, offset: float) -> GameRecord:
    """A finished game whose observations count its steps from `offset`."""
    return GameRecord(
        observations=(np.arange(length) + offset).astype(np.float32)[:, None],
        actions=np.zeros(length, np.int64),
        rewards=np.zeros(length, np.float32),
        to_play=(np.arange(length) % 2).astype(np.int8),
        legal_masks=np.ones((length, 2), bool),
        root_values=np.zeros(length, np.float32),
        policy_targets=np.full((length, 2), 0.5, np.float32),
    )


def test_board_paper_replay_keeps_the_newest_games_and_samples_a_game_first():
    """The most recent games (the paper's 1M, scaled to 2 here), whatever their lengths, each
    drawn as often as the other, as the pseudocode's sample_game then sample_position."""
    replay = dataclasses.replace(load_config(BOARD).replay, capacity=2)
    buffer = ReplayBuffer(replay, (1,), np.float32, 2, 1.0, True)
    for g, length in enumerate([40, 30, 2, 8]):
        buffer.add(whole_game(length, offset=100 * g))
    assert (buffer.num_games, len(buffer), buffer.sampleable_positions) == (2, 10, 10)
    observed = buffer.sample(4000, 5, np.random.default_rng(0)).observation[:, 0]
    assert set((observed // 100).astype(int).tolist()) == {2, 3}
    assert (observed < 300).mean() == pytest.approx(0.5, abs=0.03)
