"""AlphaZero mode end to end: `muzero train` on the rules config with tiny budgets, then
`muzero evaluate` and the agent API play its checkpoint with the search over the true rules."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from muzero.checkpoint import latest_checkpoint, load_checkpoint
from muzero.cli import main
from muzero.config import load_config
from muzero.evaluation.agent import load_agent
from muzero.networks.rules import RulesSearch
from tests.training.test_run import SMALL, read_metrics

CONFIG = Path(__file__).parents[2] / "configs" / "tictactoe_alphazero.toml"


def test_train_then_evaluate_the_alphazero_config(tmp_path, capsys):
    run_dir = tmp_path / "run"
    sets = [arg for item in [*SMALL, "training.training_steps=20"] for arg in ("--set", item)]
    assert main(["train", str(CONFIG), "--run-dir", str(run_dir), "--sync", *sets]) == 0
    config = load_config(run_dir / "config.toml")
    assert config.search.model == "rules" and config.training.num_unroll_steps == 0
    assert load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["step"] == 20
    # K = 0: the reward loss vanishes; the value and policy losses at k = 0 remain.
    losses = [m for m in read_metrics(run_dir) if "loss" in m]
    assert losses and all(m["reward_loss"] == 0.0 for m in losses)
    assert all(m["value_loss"] > 0.0 and m["policy_loss"] > 0.0 for m in losses)
    capsys.readouterr()

    argv = ["evaluate", str(run_dir), "--games", "3", "--num-simulations", "8", "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for seat in ("first", "second"):
        assert sum(result[f"{seat}_{o}"] for o in ("wins", "draws", "losses")) == 3

    agent = load_agent(run_dir, num_simulations=16)
    assert isinstance(agent.search, RulesSearch)
    # x holds squares 0 and 3, o holds 1 and 4: x wins at 6, which the rules show the agent.
    observation = np.zeros((3, 3, 2), np.int8)
    observation.reshape(9, 2)[[0, 3], 0] = 1
    observation.reshape(9, 2)[[1, 4], 1] = 1
    legal = np.array([0, 0, 1, 0, 0, 1, 1, 1, 1], bool)
    analysis = agent.analyse(observation, legal)
    assert analysis.action == 6 and analysis.q_values[6] == 1.0
