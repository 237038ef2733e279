"""EfficientZero's learner deltas (FIDELITY E1-E3): value-prefix targets and loss, the
consistency loss's per-depth projections, and a run with all three switched on."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from muzero.config import NetworkConfig, TrainingConfig, load_config
from muzero.networks import MuZeroNetwork
from muzero.networks.network import zero_last_linear
from muzero.replay.buffer import Batch
from muzero.training.learner import (
    Learner,
    consistency_loss,
    unrolled_loss,
    value_prefix_targets,
)
from muzero.training.run import run_training

ROOT = Path(__file__).parents[2]


def test_value_prefix_targets_sum_since_each_reset_golden_values():
    """H = 3 over K = 7: u_{t+1..t+3} summed, then again from u_{t+4}, then u_{t+7} alone; an
    unknown u (mask 0) masks its own prefix and the rest of its horizon."""
    reward = torch.tensor([[1.0], [2.0], [3.0], [4.0], [5.0], [6.0], [7.0]])
    mask = torch.tensor([[1.0], [1.0], [1.0], [1.0], [0.0], [1.0], [1.0]])
    prefix, known = value_prefix_targets(reward, mask, 3)
    assert prefix[:, 0].tolist() == [1, 3, 6, 4, 9, 15, 7]
    assert known[:, 0].tolist() == [1, 1, 1, 1, 0, 0, 1]
    prefix, known = value_prefix_targets(reward, None, 7)
    assert prefix[:, 0].tolist() == [1, 3, 6, 10, 15, 21, 28] and known is None
    assert value_prefix_targets(reward, None, 1)[0].equal(reward)  # H = 1: per-step rewards


def prefix_batch() -> Batch:
    """Two windows of K = 4: u = 0.5, 0.25, 0.125, 0.5, and 1, 1, 1, 1 with u_{t+2} unknown."""
    rng = np.random.default_rng(0)
    reward = np.array([[0, 0.5, 0.25, 0.125, 0.5], [0, 1, 1, 1, 1]], np.float32)
    return Batch(
        observation=rng.random((2, 4)).astype(np.float32),
        actions=np.zeros((2, 4), np.int64),
        target_value=np.zeros((2, 5), np.float32),
        target_reward=reward,
        target_policy=np.full((2, 5, 3), 1 / 3, np.float32),
        value_mask=np.ones((2, 5), np.float32),
        policy_mask=np.ones((2, 5), np.float32),
        weight=np.ones(2, np.float32),
        index=np.arange(2),
        reward_mask=np.array([[0, 1, 1, 1, 1], [0, 1, 0, 1, 1]], np.float32),
    )


@pytest.mark.parametrize(("value_prefix", "golden"), [(True, 0.90234375), (False, 0.447265625)])
def test_reward_loss_trains_the_prefix_against_its_targets(value_prefix, golden):
    """A scalar head that reads out 0 has the loss sum_k (1/K) target_k^2 (masked): with the
    value prefix (H = 2) the targets are 0.5, 0.75, 0.125, 0.625 and 1, -, 1, 2; without it,
    the step rewards."""
    config = NetworkConfig(
        hidden_size=8, value_prefix=value_prefix, lstm_hidden_size=4, lstm_horizon_len=2
    )
    network = MuZeroNetwork((4,), 3, config)
    zero_last_linear(network.reward_net)
    loss = unrolled_loss(network, prefix_batch(), TrainingConfig(num_unroll_steps=4))
    assert loss.reward == pytest.approx(golden, rel=1e-6)


def test_value_prefix_loss_is_the_same_batched_or_step_by_step(monkeypatch):
    """Without batch norm the prefix's LSTM runs once per horizon over the unroll; one call per
    step (the path of networks with batch norm) gives the same loss and gradients."""
    torch.manual_seed(0)
    config = NetworkConfig(
        hidden_size=8, value_prefix=True, lstm_hidden_size=4, lstm_horizon_len=3,
        reward_head="categorical", support_size=3,
    )  # fmt: skip
    network = MuZeroNetwork((4,), 3, config)
    results = []
    for batch_norm in (False, True):
        monkeypatch.setattr(
            "muzero.training.learner._has_batch_norm", lambda _module, bn=batch_norm: bn
        )
        network.zero_grad()
        loss = unrolled_loss(network, prefix_batch(), TrainingConfig(num_unroll_steps=4))
        loss.total.backward()
        results.append((loss.reward, torch.cat([p.grad.flatten() for p in network.parameters()])))
    (batched, batched_grads), (per_step, per_step_grads) = results
    assert batched == pytest.approx(per_step, rel=1e-6) and batched > 0
    torch.testing.assert_close(batched_grads, per_step_grads, rtol=1e-5, atol=1e-6)


def test_value_prefix_training_fits_the_prefix():
    """Fifty steps on one batch bring the prefix read-out to its targets (all within the
    scalar head's tanh range)."""
    torch.manual_seed(0)
    config = NetworkConfig(
        hidden_size=16, value_prefix=True, lstm_hidden_size=16, lstm_horizon_len=2
    )
    network = MuZeroNetwork((4,), 3, config)
    zero_last_linear(network.reward_net)  # start from prefixes of 0
    batch = prefix_batch()
    batch.reward_mask = None
    batch.target_reward[1, 1:] = 0.25
    learner = Learner(
        network,
        TrainingConfig(
            num_unroll_steps=4, learning_rate=0.02, value_loss_weight=0.0, policy_loss_weight=0.0
        ),
    )
    first = learner.train_step(batch)["reward_loss"]
    for _ in range(50):
        last = learner.train_step(batch)["reward_loss"]
    assert first == pytest.approx(0.23046875, rel=1e-6) and last < 0.05 * first


def test_consistency_projects_each_unroll_depth_as_its_own_batch():
    """The projector's batch norms see one depth at a time (EZ's per-step calls): shifting every
    state of one depth by the same vector changes none of the losses, which pooled statistics
    over all depths would."""
    torch.manual_seed(0)
    network = MuZeroNetwork((4,), 3, NetworkConfig(hidden_size=8, projection_size=16))
    unrolled = torch.rand(3, 6, 8)
    observation = torch.rand(6, 3, 4)
    mask = torch.ones(3, 6)
    before = consistency_loss(network, unrolled, observation, mask)
    shifted = unrolled.clone()
    shifted[1] += torch.linspace(0.5, 2.0, 8)
    after = consistency_loss(network, shifted, observation, mask)
    torch.testing.assert_close(after, before, atol=1e-5, rtol=1e-4)
    assert before.abs().min() > 0


def test_sync_run_with_every_efficientzero_switch(tmp_path):
    """configs/efficientzero_cartpole.toml end to end with tiny budgets: value prefix, aged
    horizons closed by the target network, and the consistency loss, all trained and logged."""
    config = load_config(
        ROOT / "configs" / "efficientzero_cartpole.toml",
        [
            "search.num_simulations=4",
            "selfplay.games_per_actor=8",
            "training.batch_size=16",
            "training.min_replay_positions=100",
            "training.checkpoint_interval=20",
            "training.log_interval_seconds=0",
            "training.train_ratio=0.1",
            "training.training_steps=20",
            "replay.age_tau=50",
            "evaluation.games=0",
        ],
    )
    trainer = run_training(config, tmp_path / "run", sync=True)
    assert trainer.learner.step == 20
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    steps = [m for m in map(json.loads, lines) if "loss" in m]
    assert len(steps) >= 20
    for key in ("reward_loss", "consistency_loss", "value_loss"):
        assert all(np.isfinite(m[key]) for m in steps), key
    assert trainer.learner.target_network is not None
    assert trainer.buffer.td_horizon(np.arange(len(trainer.buffer))).min() < 5  # aged data


def test_efficientzero_configs_switch_on_all_three():
    for name in ("efficientzero_minatar_breakout.toml", "efficientzero_cartpole.toml"):
        config = load_config(ROOT / "configs" / name)
        assert config.network.value_prefix and config.network.projection_size > 0, name
        assert config.training.consistency_loss_weight > 0, name
        assert config.replay.td_steps_schedule == "age", name
