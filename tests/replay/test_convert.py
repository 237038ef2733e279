"""`muzero convert`: gymnasium-style `.npz` episodes to a replay store that the learner and the log
tools read like any run's; bad files are named and skipped."""

import sys
from pathlib import Path

import numpy as np
import pytest

from muzero.cli import main
from muzero.config import load_config
from muzero.environment import make_game
from muzero.replay.convert import ConvertError, GameShape, convert_episodes, game_shape
from muzero.replay.logs.catalog import open_logs
from muzero.replay.store import read_games, read_metadata
from muzero.training.offline import read_dataset

CARTPOLE = GameShape("CartPole-v1", (4,), np.dtype(np.float32), 2)


def episode(steps: int, seed: int = 0, final: bool = True) -> dict[str, np.ndarray]:
    """A CartPole-shaped episode: float64 observations (with the one after the last action when
    `final`), actions 0/1 and rewards 1, as gymnasium hands them out."""
    rng = np.random.default_rng(seed)
    return {
        "observations": rng.normal(size=(steps + int(final), 4)),
        "actions": rng.integers(0, 2, steps),
        "rewards": np.ones(steps),
    }


def save(directory: Path, name: str, arrays: dict[str, np.ndarray]) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{name}.npz"
    np.savez(path, **arrays)
    return path


def test_an_episode_round_trips_through_the_store(tmp_path):
    arrays = episode(7, seed=1)
    arrays["truncated"] = np.array([False] * 6 + [True])
    save(tmp_path / "eps", "ep0", arrays)
    given = episode(5, seed=2, final=False)
    given["policy"] = np.tile([0.25, 0.75], (5, 1))
    given["values"] = np.arange(5.0)
    save(tmp_path / "eps", "ep1", given)
    result = convert_episodes(tmp_path / "eps", tmp_path / "out.mcap", CARTPOLE)
    assert (result.episodes, result.steps, result.skipped) == (2, 12, [])
    read = read_games(tmp_path / "out.mcap")
    assert read.finished and not read.problems
    first, second = read.games
    assert first.game_id == "eps-ep0" and first.game == "CartPole-v1"
    np.testing.assert_array_equal(first.observations, arrays["observations"][:7].astype(np.float32))
    np.testing.assert_array_equal(first.actions, arrays["actions"])
    np.testing.assert_array_equal(first.rewards, arrays["rewards"])
    # No policy given: the one-hot of the action taken; no values: 0.
    np.testing.assert_array_equal(first.policy_targets, np.eye(2)[arrays["actions"]])
    np.testing.assert_array_equal(first.root_values, np.zeros(7))
    assert not first.terminated and first.episode_return == 7.0  # truncated: a time limit's cut
    assert second.terminated and second.episode_return == 5.0
    np.testing.assert_allclose(second.policy_targets, np.tile([0.25, 0.75], (5, 1)))
    np.testing.assert_array_equal(second.root_values, np.arange(5.0))
    assert second.legal_masks.all() and (second.to_play == 0).all()
    assert read_metadata(tmp_path / "out.mcap")["muzero"]["game"] == "CartPole-v1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eps", "out.mcap"]


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (lambda a: a.pop("rewards"), "missing array 'rewards' (has actions, observations)"),
        (lambda a: a.update(rewards=np.ones(3)), "rewards has shape [3], expected [6]"),
        (
            lambda a: a.update(observations=np.zeros((3, 4))),
            "observations has 3 steps, actions has 6 (expected T or T + 1)",
        ),
        (
            lambda a: a.update(actions=np.array([0, 1, 2, 0, 1, 0])),
            "action 2 at step 2 out of range [0, 2) of CartPole-v1",
        ),
        (
            lambda a: a.update(observations=np.zeros((6, 3))),
            "observations of shape [3] per step; CartPole-v1 has [4]",
        ),
        (
            lambda a: a.update(terminated=np.array([0, 0, 1, 0, 0, 1])),
            "terminated is set at step 2 before the last step (one episode per file)",
        ),
        (
            lambda a: a.update(policy=np.full((6, 2), 0.7)),
            "policy rows must be distributions (non-negative, summing to 1)",
        ),
    ],
)
def test_a_bad_file_is_named_with_what_is_wrong_and_skipped(tmp_path, change, problem):
    save(tmp_path / "eps", "a_good", episode(4))
    bad = episode(6)
    change(bad)
    path = save(tmp_path / "eps", "b_bad", bad)
    result = convert_episodes(tmp_path / "eps", tmp_path / "out.mcap", CARTPOLE)
    assert result.episodes == 1
    assert result.skipped == [f"{path}: {problem}; skipped"]
    assert [g.game_id for g in read_games(tmp_path / "out.mcap").games] == ["eps-a_good"]


def test_nothing_usable_is_an_error_and_writes_nothing(tmp_path):
    (tmp_path / "eps").mkdir()
    (tmp_path / "eps" / "x.npz").write_bytes(b"not a zip file")
    with pytest.raises(ConvertError, match=r"no usable episode in 1 file\(s\); first: .*x.npz: "
                       r"not a readable .npz file"):  # fmt: skip
        convert_episodes(tmp_path / "eps", tmp_path / "out.mcap", CARTPOLE)
    assert [p.name for p in tmp_path.iterdir()] == ["eps"]  # no store, no work folder
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConvertError, match="empty: no .npz episode files"):
        convert_episodes(tmp_path / "empty", tmp_path / "out.mcap", CARTPOLE)


def test_output_and_game_are_checked(tmp_path):
    save(tmp_path / "eps", "a", episode(3))
    (tmp_path / "taken.mcap").write_bytes(b"")
    with pytest.raises(ConvertError, match="taken.mcap: already exists"):
        convert_episodes(tmp_path / "eps", tmp_path / "taken.mcap", CARTPOLE)
    with pytest.raises(ConvertError, match="must end in .mcap"):
        convert_episodes(tmp_path / "eps", tmp_path / "out.npz", CARTPOLE)
    with pytest.raises(ConvertError, match="a two-player game"):
        game_shape("tictactoe")
    with pytest.raises(ConvertError, match="unknown game"):
        game_shape("no_such_game")


def test_progress_is_shown_and_skips_as_they_come(tmp_path, capsys):
    for i in range(3):
        save(tmp_path / "eps", f"e{i}", episode(2, seed=i))
    save(tmp_path / "eps", "z", {"actions": np.zeros(2)})
    convert_episodes(tmp_path / "eps", tmp_path / "out.mcap", CARTPOLE, sys.stderr, 0.0)
    err = capsys.readouterr().err.splitlines()
    assert [line for line in err if line.startswith("converting:")] == [
        f"converting: {i} of 4 files" for i in range(1, 5)
    ]
    assert any(line.startswith("warning: ") and "z.npz: missing array" in line for line in err)


def test_cli_writes_a_store_the_learner_and_the_log_tools_read(tmp_path, capsys):
    for i in range(3):
        save(tmp_path / "eps", f"e{i}", episode(10 + i, seed=i))
    out = tmp_path / "data" / "cartpole.mcap"
    code = main(["convert", str(tmp_path / "eps"), str(out), "--game", "CartPole-v1"])
    assert code == 0
    assert f"wrote {out}: 3 episodes, 33 steps" in capsys.readouterr().err
    catalog = open_logs(out)
    assert not catalog.warnings and len(catalog.entries) == 3
    config = load_config(Path(__file__).parents[2] / "configs" / "unplugged_cartpole.toml")
    dataset = read_dataset([out], config, make_game(config, 1, seed=0))
    assert dataset.num_games == 3 and dataset.num_positions == 33 and not dataset.warnings
    code = main(["convert", str(tmp_path / "eps"), str(out), "--game", "CartPole-v1"])
    assert code == 2 and "already exists" in capsys.readouterr().err
