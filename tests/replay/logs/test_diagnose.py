"""Model diagnosis: predictions against recorded values and rewards per start and unroll depth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from muzero.checkpoint import CheckpointError, save_checkpoint
from muzero.cli import main
from muzero.config import load_config
from muzero.environment import build_network
from muzero.networks.network import NetworkOutput
from muzero.replay.logs.diagnose import diagnose, format_diagnosis, load_model, plot_errors
from muzero.replay.records import GameRecord
from tests.replay.fixtures import X_WINS, tictactoe_game, write_run

CONFIG = Path(__file__).parents[3] / "configs" / "tictactoe.toml"
nan = np.nan


class CountingModel(torch.nn.Module):
    """A hand-made model: the hidden state counts steps from o_t (whose first entry is t).

    v^k = 0.1 (t + k): it knows where it is; r^k = a_{t+k-1}: it reports the action as reward.
    """

    def _out(self, hidden: torch.Tensor, reward: torch.Tensor) -> NetworkOutput:
        b = hidden.shape[0]
        zeros = torch.zeros(b, 1)
        return NetworkOutput(hidden, 0.1 * hidden[:, 0], reward, torch.zeros(b, 3), zeros, zeros)

    def initial_inference(self, observation: torch.Tensor) -> NetworkOutput:
        hidden = observation.float()[:, :1]
        return self._out(hidden, torch.zeros(hidden.shape[0]))

    def recurrent_inference(self, hidden: torch.Tensor, action: torch.Tensor) -> NetworkOutput:
        return self._out(hidden + 1, action.float())


def one_player_game(terminated: bool = True) -> GameRecord:
    steps = 4
    obs = np.zeros((steps, 2), np.float32)
    obs[:, 0] = np.arange(steps)
    return GameRecord(
        observations=obs,
        actions=np.array([1, 2, 0, 0], np.int64),
        rewards=np.array([1, 2, 3, 0], np.float32),
        to_play=np.zeros(steps, np.int8),
        legal_masks=np.ones((steps, 3), bool),
        root_values=np.array([0.0, 0.1, 0.2, 0.5], np.float32),
        policy_targets=np.full((steps, 3), 1 / 3, np.float32),
        game_id="one",
        game="counting",
        terminated=terminated,
    )


def test_diagnosis_numbers_on_a_hand_made_model() -> None:
    diag = diagnose(CountingModel(), one_player_game(), depth=2, trained_depth=1)
    # Positions p = t + k: values 0.1 p; p = 4 is the absorbing state after the last move.
    np.testing.assert_allclose(
        diag.pred_value, [[0, 0.1, 0.2], [0.1, 0.2, 0.3], [0.2, 0.3, 0.4], [0.3, 0.4, nan]]
    )
    # r^k = a_{t+k-1} with actions [1, 2, 0, 0].
    np.testing.assert_allclose(
        diag.pred_reward, [[nan, 1, 2], [nan, 2, 0], [nan, 0, 0], [nan, 0, nan]]
    )
    # Returns (gamma 1, Monte Carlo): z = [6, 5, 3, 0], and 0 at the absorbing state.
    np.testing.assert_allclose(diag.return_value, [[6, 5, 3], [5, 3, 0], [3, 0, 0], [0, 0, nan]])
    np.testing.assert_allclose(
        diag.search_value,
        [[0, 0.1, 0.2], [0.1, 0.2, 0.5], [0.2, 0.5, nan], [0.5, nan, nan]],
        rtol=1e-6,
    )
    np.testing.assert_allclose(
        diag.target_reward, [[nan, 1, 2], [nan, 2, 3], [nan, 3, 0], [nan, 0, nan]]
    )
    summary = diag.by_depth()
    # |v - z| at k=0: |0-6|, |0.1-5|, |0.2-3|, |0.3-0| -> mean 3.5.
    np.testing.assert_allclose(summary["value_vs_return"], [3.5, (4.9 + 2.8 + 0.3 + 0.4) / 4,
                                                            (2.8 + 0.3 + 0.4) / 3])  # fmt: skip
    # nu = [0, 0.1, 0.2, 0.5]: only position 3 is off, by 0.2.
    np.testing.assert_allclose(summary["value_vs_search"], [0.2 / 4, 0.2 / 3, 0.2 / 2], rtol=1e-6)
    np.testing.assert_allclose(summary["reward"], [nan, 3 / 4, 3 / 3])
    assert summary["count_return"].tolist() == [4, 4, 3]
    assert summary["count_reward"].tolist() == [0, 4, 3]
    text = format_diagnosis(diag, "title")
    assert text.splitlines()[:6] == [
        "title",
        text.splitlines()[1],
        "  k    n  |v - search|  |v - return|  |r - reward|",
        "  0     4        0.0500        3.5000             -",
        "  1     4        0.0667        2.1000        0.7500",
        "  2*    3        0.1000        1.1667        1.0000",
    ]
    assert "* beyond the 1 steps the network was trained to unroll" in text


def test_discount_two_players_and_cut_games() -> None:
    cut = diagnose(CountingModel(), one_player_game(terminated=False), depth=1, discount=0.5)
    # A cut game bootstraps from its last root value: z_3 = nu_3, z_t = u_{t+1} + 0.5 z_{t+1}.
    z3 = 0.5
    z2 = 3 + 0.5 * z3
    np.testing.assert_allclose(cut.return_value[:, 0], [1 + 0.5 * (2 + 0.5 * z2), 2 + 0.5 * z2,
                                                        z2, z3])  # fmt: skip
    # No value target after the last move of a cut game, but the reward is real.
    assert np.isnan(cut.pred_value[3, 1]) and np.isnan(cut.return_value[3, 1])
    assert cut.pred_reward[3, 1] == 0 and cut.target_reward[3, 1] == 0
    board = tictactoe_game(X_WINS, "x")
    board.observations = np.zeros((5, 2), np.float32)  # the counting model reads entry 0
    two = diagnose(CountingModel(), board, depth=1, discount=1.0, two_player=True)
    np.testing.assert_allclose(two.return_value[:, 0], [1, -1, 1, -1, 1])


def test_diagnosis_matches_the_network_unrolled_by_hand(tmp_path: Path) -> None:
    config = load_config(CONFIG, ["network.hidden_size=8"])
    torch.manual_seed(0)
    network, _ = build_network(config)
    record = tictactoe_game(X_WINS, "g")
    diag = diagnose(network, record, depth=3, batch_size=2)  # batches of 2 starts
    with torch.no_grad():
        out = network.initial_inference(torch.as_tensor(record.observations[1:2]))
        for a in record.actions[1:4]:
            out = network.recurrent_inference(out.hidden, torch.tensor([a]))
    assert diag.pred_value[1, 3] == pytest.approx(float(out.value[0]), abs=1e-6)
    assert diag.pred_reward[1, 3] == pytest.approx(float(out.reward[0]), abs=1e-6)
    png = plot_errors(diag, tmp_path / "e.png", "t")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _checkpoint(directory: Path, game: str = "tictactoe") -> Path:
    config = load_config(CONFIG, ["network.hidden_size=8", f"game.name={game}"])
    network, probe = build_network(config)
    return save_checkpoint(
        directory, network, None, 42, config, probe.observation_shape, probe.num_actions
    )


def test_cli_model_diagnosis(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = write_run(tmp_path / "run", [tictactoe_game(X_WINS, "g0")])
    _checkpoint(run / "checkpoints")
    plot = tmp_path / "plot.png"
    argv = ["replay", str(run), "--game", "g0", "--model", str(run), "--plot", str(plot)]
    assert main([*argv, "--depth", "5"]) == 0
    out, err = capsys.readouterr()
    assert "(step 42, trained to unroll 3) on game g0 (5 steps)" in out.splitlines()[0]
    assert "  4*" in out and "  5*" in out
    assert err == f"wrote {plot}\n" and plot.exists()
    assert main([*argv, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    diag = doc["diagnosis"]
    assert diag["depth"] == 3 and diag["trained_depth"] == 3
    assert len(diag["pred_value"]) == 5 and len(diag["pred_value"][0]) == 4
    assert doc["steps"][0]["model_value"] == diag["pred_value"][0][0]
    assert doc["steps"][2]["model_reward"] == diag["pred_reward"][2][1]
    assert main([*argv, "--step"]) == 0
    assert "   model " in capsys.readouterr().out


def test_checkpoint_for_another_game(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = write_run(tmp_path / "run", [tictactoe_game(X_WINS, "g0")])
    path = _checkpoint(tmp_path / "c4", "connect_four")
    with pytest.raises(CheckpointError, match="is for game 'connect_four', but game 'g0'"):
        load_model(path, tictactoe_game(X_WINS, "g0"))
    assert main(["replay", str(run), "--game", "g0", "--model", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"muzero: error: {path}: checkpoint is for game 'connect_four', but game 'g0' is "
        "'tictactoe'\n"
    )
