"""The Q-spread report: the spread of the model's one-step Q-values across actions."""

import math

import numpy as np
import pytest
import torch

from muzero.config import NetworkConfig
from muzero.diagnostics import one_step
from muzero.diagnostics.one_step import one_step_q
from muzero.diagnostics.q_spread import per_action, q_spread, sample_positions
from muzero.networks import MuZeroNetwork
from muzero.replay.records import GameRecord


def test_golden_spread_entropies_and_agreement():
    q = np.array([[0.0, 1.0, 3.0], [2.0, 2.0, 5.0]])
    legal = np.array([[True, True, True], [True, True, False]])  # the 5 is illegal
    logits = np.zeros((2, 3))
    target = np.array([[0.0, 0.0, 1.0], [0.5, 0.5, 0.0]])
    stats = q_spread(q, logits, target, legal)
    assert stats["positions"] == 2
    # spreads [3, 0]: linear percentiles between them.
    assert stats["spread_p10"] == pytest.approx(0.3)
    assert stats["spread_p50"] == pytest.approx(1.5)
    assert stats["spread_p90"] == pytest.approx(2.7)
    # std of [0, 1, 3] is sqrt(14/9); of [2, 2] is 0.
    assert stats["std_p50"] == pytest.approx(math.sqrt(14 / 9) / 2)
    # Uniform logits over the legal actions: ln 3 and ln 2.
    assert stats["prior_entropy"] == pytest.approx((math.log(3) + math.log(2)) / 2)
    assert stats["max_entropy"] == pytest.approx((math.log(3) + math.log(2)) / 2)
    assert stats["target_entropy"] == pytest.approx(math.log(2) / 2)
    # Best by Q: action 2, then 0 (ties go to the first). Prior argmax 0 twice; targets 2, 0.
    assert stats["prior_argmax_is_best_q"] == 0.5
    assert stats["target_argmax_is_best_q"] == 1.0


def test_golden_per_action_means_skip_illegal_actions():
    q = np.array([[0.0, 1.0, 3.0], [2.0, 2.0, 5.0]])
    legal = np.array([[True, True, True], [True, True, False]])
    target = np.array([[0.0, 0.0, 1.0], [0.5, 0.5, 0.0]])
    stats = per_action(q, target, legal)
    # Action 2 is legal only in the first position: its mean is 3, not (3 + 5) / 2.
    assert stats["q_mean_by_action"] == [1.0, 1.5, 3.0]
    assert stats["target_share_by_action"] == [0.25, 0.25, 0.5]
    never = per_action(q, target, np.array([[True, True, False], [True, True, False]]))
    assert never["q_mean_by_action"][2] is None  # JSON null: never legal


def test_a_position_without_legal_actions_is_an_error():
    with pytest.raises(ValueError, match="at least one legal action"):
        q_spread(np.zeros((1, 2)), np.zeros((1, 2)), np.full((1, 2), 0.5), np.zeros((1, 2), bool))


def record(game: int, length: int) -> GameRecord:
    # Each observation holds (game, step), to check where the draws come from.
    steps = np.arange(length)
    return GameRecord(
        observations=np.stack([np.full(length, game), steps], 1).astype(np.float32),
        actions=np.zeros(length, np.int64),
        rewards=np.zeros(length, np.float32),
        to_play=np.zeros(length, np.int8),
        legal_masks=np.ones((length, 2), bool),
        root_values=np.zeros(length, np.float32),
        policy_targets=np.stack([steps / 10, 1 - steps / 10], 1).astype(np.float32),
    )


def test_positions_are_distinct_real_steps_of_the_records():
    records = [record(0, 3), record(1, 0), record(2, 5)]
    obs, target, legal = sample_positions(records, 100, np.random.default_rng(0))
    assert obs.shape == (8, 2) and legal.all()  # all 8 steps, no more
    assert {tuple(o) for o in obs.astype(int)} == {(0, t) for t in range(3)} | {
        (2, t) for t in range(5)
    }
    np.testing.assert_allclose(target[:, 0], obs[:, 1] / 10, atol=1e-6)  # the step's own target
    with pytest.raises(ValueError, match="no positions"):
        sample_positions([record(0, 0)], 5, np.random.default_rng(0))


def test_one_step_q_is_reward_plus_discounted_value_of_each_action():
    torch.manual_seed(0)
    config = NetworkConfig(hidden_size=8, num_layers=1, value_head="categorical",
                           reward_head="categorical", support_size=5)  # fmt: skip
    network = MuZeroNetwork((4,), 3, config).eval()
    for p in network.parameters():  # the categorical heads start at zero: make them say something
        torch.nn.init.normal_(p, std=0.5)
    observation = np.random.default_rng(0).normal(size=(2, 4)).astype(np.float32)
    logits, q = one_step_q(network, observation, discount=0.9)
    assert q.shape == (2, 3) and logits.shape == (2, 3)
    with torch.no_grad():
        root = network.initial_inference(torch.as_tensor(observation))
        for a in range(3):
            step = network.recurrent_inference(root.hidden, torch.full((2,), a))
            np.testing.assert_allclose(q[:, a], step.reward + 0.9 * step.value, rtol=1e-5)
    np.testing.assert_allclose(logits, root.policy_logits, rtol=1e-5)
    assert np.ptp(q) > 0  # the check above compared something
    # Two players: the child's value is the opponent's, so it counts against the mover.
    _, q2 = one_step_q(network, observation, discount=0.9, two_player=True)
    with torch.no_grad():
        step = network.recurrent_inference(root.hidden, torch.full((2,), 1))
    np.testing.assert_allclose(q2[:, 1], step.reward - 0.9 * step.value, rtol=1e-5)


def test_one_step_q_in_chunks_matches_one_pass(monkeypatch):
    torch.manual_seed(1)
    network = MuZeroNetwork((4,), 3, NetworkConfig(hidden_size=8, num_layers=1)).eval()
    for p in network.parameters():
        torch.nn.init.normal_(p, std=0.5)
    observation = np.random.default_rng(1).normal(size=(5, 4)).astype(np.float32)
    logits, q = one_step_q(network, observation, discount=0.9)
    monkeypatch.setattr(one_step, "CHUNK", 2)  # chunks of 2, 2 and 1 positions
    chunked_logits, chunked_q = one_step_q(network, observation, discount=0.9)
    np.testing.assert_allclose(chunked_q, q, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(chunked_logits, logits, rtol=1e-5, atol=1e-6)
    assert np.ptp(q) > 0


def test_stacked_positions_hold_the_record_history():
    # Frames [T, 1, 1, 1] hold 10 + t; actions are t: a stack of 2 is [frame t-1, frame t,
    # the action before frame t-1, the action before frame t], zero before the record starts.
    length = 4
    frames = (10 + np.arange(length, dtype=np.float32)).reshape(length, 1, 1, 1)
    stacked = GameRecord(
        observations=frames,
        actions=np.arange(length, dtype=np.int64),
        rewards=np.zeros(length, np.float32),
        to_play=np.zeros(length, np.int8),
        legal_masks=np.ones((length, 2), bool),
        root_values=np.zeros(length, np.float32),
        policy_targets=np.full((length, 2), 0.5, np.float32),
    )
    obs, _, _ = sample_positions([stacked], 10, np.random.default_rng(0), stack=2)
    assert obs.shape == (4, 4, 1, 1)
    rows = {tuple(o) for o in obs[:, :, 0, 0].astype(int).tolist()}
    assert rows == {(0, 10, 0, 0), (10, 11, 0, 0), (11, 12, 0, 1), (12, 13, 1, 2)}
