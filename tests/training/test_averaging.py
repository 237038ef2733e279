"""Polyak averaging of the weights (training.ema_decay): the formula, the learner, checkpoints."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from muzero.checkpoint import evaluation_state, latest_checkpoint, load_checkpoint
from muzero.config import ConfigError, NetworkConfig, TrainingConfig, from_dict
from muzero.evaluation.agent import agent_from_payload
from muzero.networks import MuZeroNetwork
from muzero.training.averaging import WeightAverage, average_rate
from muzero.training.learner import Learner
from muzero.training.run import run_training
from tests.training.test_learner import K, real_batch
from tests.training.test_run import small_config


def scalar_net(value: float) -> nn.Module:
    net = nn.BatchNorm1d(1)  # a weight, a bias, float running stats and an integer counter
    set_to(net, value)
    return net


def set_to(net: nn.Module, value: float, count: int = 0) -> None:
    with torch.no_grad():
        net.weight.fill_(value)
        net.bias.fill_(-value)
        net.running_mean.fill_(value)
    net.num_batches_tracked.fill_(count)


def test_average_rate_golden_values():
    assert average_rate(0.5, 1) == 1.0
    assert average_rate(0.5, 2) == pytest.approx(0.5 / 0.75)
    assert average_rate(0.5, 3) == pytest.approx(0.5 / 0.875)
    assert average_rate(0.0, 7) == 1.0
    assert average_rate(0.9998, 10**7) == pytest.approx(2e-4)


def test_average_is_the_bias_corrected_weighted_mean():
    """Weights 1, 2, 3 with decay 0.5: (0.25 * 1 + 0.5 * 2 + 1 * 3) / 1.75 = 17 / 7."""
    net = scalar_net(0.0)  # the initial weights carry no weight once updates begin
    average = WeightAverage(net, 0.5)
    for step, value in enumerate((1.0, 2.0, 3.0), start=1):
        set_to(net, value, count=step)
        average.update(net)
    assert average.state["weight"].item() == pytest.approx(17 / 7)
    assert average.state["bias"].item() == pytest.approx(-17 / 7)
    assert average.state["running_mean"].item() == pytest.approx(17 / 7)
    assert average.state["num_batches_tracked"].item() == 3  # integers are copied, not averaged
    assert net.weight.item() == 3.0  # the live network is untouched


@settings(max_examples=50, deadline=None)
@given(
    decay=st.floats(0.0, 0.99),
    values=st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=30),
)
def test_average_matches_the_explicit_weighted_mean(decay, values):
    net = scalar_net(0.0)
    average = WeightAverage(net, decay)
    for value in values:
        set_to(net, value)
        average.update(net)
    t = len(values)
    weights = [decay ** (t - i) for i in range(1, t + 1)]
    expected = sum(w * v for w, v in zip(weights, values, strict=True)) / sum(weights)
    assert average.state["weight"].item() == pytest.approx(expected, rel=1e-4, abs=1e-4)


def test_bad_decay_is_refused():
    with pytest.raises(ValueError, match="decay"):
        WeightAverage(scalar_net(0.0), 1.0)
    with pytest.raises(ConfigError, match=r"training.ema_decay = 1.0 .*\[0, 1\)"):
        from_dict({"training": {"ema_decay": 1.0}}, "run.toml")


def test_learner_averages_after_each_step_and_only_when_asked():
    torch.manual_seed(0)
    network = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp"))
    learner = Learner(network, TrainingConfig(num_unroll_steps=K, ema_decay=0.9))
    assert Learner(network, TrainingConfig(num_unroll_steps=K)).average is None
    first = {k: v.clone() for k, v in network.state_dict().items()}
    learner.train_step(real_batch())
    # One update: the average is the weights after the step, not the initial ones.
    assert learner.average.updates == 1
    for key, value in network.state_dict().items():
        assert torch.equal(learner.average.state[key], value)
    after_one = {k: v.clone() for k, v in network.state_dict().items()}
    learner.train_step(real_batch())
    rate = average_rate(0.9, 2)
    moved = [
        k for k, v in first.items() if v.is_floating_point() and not torch.equal(v, after_one[k])
    ]
    key = moved[0]
    live = network.state_dict()[key]
    expected = after_one[key] + rate * (live - after_one[key])
    torch.testing.assert_close(learner.average.state[key], expected)
    assert not torch.equal(learner.average.state[key], live)


def test_checkpoints_carry_the_average_and_evaluation_plays_it(tmp_path):
    """Saved every checkpoint, restored on resume, and what evaluation and agents load."""
    run_dir = tmp_path / "run"
    trainer = run_training(
        small_config("training.training_steps=40", "training.ema_decay=0.9"), run_dir, sync=True
    )
    payload = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))
    saved = payload["average"]
    assert saved["updates"] == 40 and saved["decay"] == 0.9
    differs = [k for k, v in saved["model"].items() if v.is_floating_point()]
    assert any(not torch.equal(saved["model"][k], payload["model"][k]) for k in differs)
    assert evaluation_state(payload) is saved["model"]
    assert evaluation_state(payload, averaged=False) is payload["model"]

    averaged, live = agent_from_payload(payload), agent_from_payload(payload, averaged=False)
    assert averaged.averaged and not live.averaged
    for k in differs:
        assert torch.equal(averaged.network.state_dict()[k], saved["model"][k])
        assert torch.equal(live.network.state_dict()[k], payload["model"][k])
    # The in-training evaluation plays a copy with the averaged weights, not the live network.
    assert trainer._evaluation_network() is not trainer.network

    resumed = run_training(
        None, sync=True, resume=run_dir, overrides=["training.training_steps=50"]
    )
    assert resumed.learner.average.updates == 50  # went on from the saved 40


def test_without_averaging_checkpoints_and_agents_use_the_live_weights(tmp_path):
    trainer = run_training(small_config("training.training_steps=20"), tmp_path / "r", sync=True)
    payload = load_checkpoint(latest_checkpoint(tmp_path / "r" / "checkpoints"))
    assert "average" not in payload
    assert evaluation_state(payload) is payload["model"]
    assert not agent_from_payload(payload).averaged
    assert trainer._evaluation_network() is trainer.network
