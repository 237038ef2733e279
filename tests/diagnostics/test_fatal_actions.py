"""The fatal-action report: the one-step Q of the moves that end a MinAtar episode, and others."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from muzero.config import load_config
from muzero.diagnostics.fatal_actions import (
    auc_by_action,
    by_action,
    by_outcome,
    fatal_actions,
    format_fatal_actions,
    pair_scores,
    prior_auc,
    rank_auc,
)
from muzero.networks.network import NetworkOutput

CONFIGS = Path(__file__).parents[2] / "configs"


def test_pairs_compare_every_fatal_action_with_every_safe_one():
    fatal = np.array([False, True, False, False, False, False])
    q = np.array([0.5, 0.2, 0.9, 0.1, 0.5, 0.5])
    # The fatal action's 0.2 against the safe 0.5, 0.9, 0.1, 0.5, 0.5.
    assert pair_scores(q, fatal) == [1.0, 1.0, 0.0, 1.0, 1.0]
    # Two fatal actions against two safe ones, one of them tied: 2.5 of 4.
    two = pair_scores(np.array([0.1, 0.5, 0.5, 0.9]), np.array([True, True, False, False]))
    assert two == [1.0, 1.0, 0.5, 1.0] and sum(two) / len(two) == 0.875


def test_by_action_golden_values():
    fatal = [np.array([True, False, False]), np.array([True, True, False])]
    q = [np.array([0.0, 1.0, 2.0]), np.array([1.0, 0.0, 4.0])]
    assert by_action(fatal, q) == {
        "fatal_rate_by_action": [1.0, 0.5, 0.0],
        "q_mean_by_action": [0.5, 0.5, 3.0],
    }
    assert by_action([], []) == {"fatal_rate_by_action": None, "q_mean_by_action": None}


def test_reference_scores_golden_values():
    """The state-blind reference (prior_auc), the per-action AUC and the Q by outcome."""
    assert rank_auc(np.array([0.0, 1.0]), np.array([1.0, 2.0])) == 0.875  # 3 wins and a tie of 4
    fatal = [np.array(m) for m in ([True, False, False], [True, True, False], [False, False, True])]
    # Fatal rates [2/3, 1/3, 1/3]: the pairs score 2/2, 1.5/2 (a tie) and 0.5/2 (a loss, a tie).
    assert prior_auc(fatal) == 4 / 6
    assert prior_auc([]) is None
    q = [np.array(v) for v in ([0.0, 1.0, 2.0], [1.0, 0.0, 4.0], [2.0, 0.0, 0.0])]
    # Action 1 is fatal at the second point only: Q 0 against the safe 1 and 0 (a tie).
    assert auc_by_action(fatal, q) == [1.0, 0.75, 1.0]
    assert auc_by_action([np.array([True, False])], [np.array([0.0, 1.0])]) == [None, None]
    assert auc_by_action([], []) is None
    out = by_outcome(
        [np.array([True, False, False]), np.array([False, False, False])],
        [np.array([1.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])],  # a fatal reward is "fatal"
        [np.array([0.1, 2.0, 3.0]), np.array([4.0, 5.0, 6.0])],
    )
    assert out == {
        "fatal": [0.1, None, None],
        "reward": [4.0, 2.0, None],
        "neither": [None, 5.0, 4.5],
    }
    assert by_outcome([], [], []) == {"fatal": None, "reward": None, "neither": None}


class FixedQ(torch.nn.Module):
    """A model whose one-step Q is the same in every state: r = -0.1 a, v = 1 and the
    continuation 0.5 for action 1 (1 for the others), so Q = -0.1 a + 0.99 c; f's logits are 0."""

    num_actions = 6

    def __init__(self):
        super().__init__()
        self.unused = torch.nn.Parameter(torch.zeros(1))

    def initial_inference(self, observation: torch.Tensor) -> NetworkOutput:
        b = observation.shape[0]
        zeros = torch.zeros(b)
        return NetworkOutput(torch.zeros(b, 1), zeros, zeros, torch.zeros(b, 6), zeros, zeros)

    def recurrent_inference(self, hidden: torch.Tensor, action: torch.Tensor) -> NetworkOutput:
        b = hidden.shape[0]
        continuation = torch.where(action == 1, 0.5, 1.0)
        return NetworkOutput(
            hidden, torch.ones(b), -0.1 * action.float(), torch.zeros(b, 6), hidden, hidden,
            continuation,
        )  # fmt: skip


def test_episodes_of_a_fixed_model_report_its_q():
    config = load_config(CONFIGS / "minatar_asterix.toml")
    agent = SimpleNamespace(config=config, network=FixedQ(), game=config.game.name)
    stats = fatal_actions(agent, episodes=2, act="raw", seed=2)
    want = [0.99, 0.395, 0.79, 0.69, 0.59, 0.49]  # Q of actions 0..5
    assert stats["episodes"] == 2 and stats["steps"] > 2 and stats["choice_points"] > 0
    assert stats["q_mean_by_action"] == pytest.approx(want, abs=1e-4)
    for outcome in stats["q_mean_by_outcome"].values():
        assert all(
            x is None or x == pytest.approx(w, abs=1e-4) for x, w in zip(outcome, want, strict=True)
        )
    # A Q blind to the state tells no deadly state from a safe one for the same move.
    assert {x for x in stats["q_auc_by_action"] if x is not None} == {0.5}
    # A fatal move ends the episode, so the agent (always 'noop': the argmax of f's zero logits)
    # can have taken at most one in each.
    assert stats["fatal_choices"] <= 2
    assert stats["pairs"] > 0 and 0 <= stats["q_auc"] <= 1
    lines = format_fatal_actions(stats)
    assert lines[0].startswith("fatal actions, acting by raw: episodes 2, mean return ")
    assert len(lines) == 2 + 6
    with pytest.raises(ValueError, match="act must be one of raw, q, search"):
        fatal_actions(agent, 1, act="dqn")


def test_a_board_game_cannot_be_stepped_in_copies():
    config = load_config(CONFIGS / "tictactoe.toml")
    agent = SimpleNamespace(config=config, network=FixedQ(), game=config.game.name)
    with pytest.raises(ValueError, match="tictactoe: only MinAtar games"):
        fatal_actions(agent, 1)
