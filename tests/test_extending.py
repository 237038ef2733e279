"""docs/extending.md's worked example runs as written: its `# example: nim` blocks (the kernel,
its registration and its config) are executed, and the game is trained and evaluated against
random through the `muzero` command, as the doc does."""

from __future__ import annotations

import json
import re
import types
from pathlib import Path

import numpy as np
import pytest

import games
from games.base import BoardVectorGame, VectorGame
from muzero.checkpoint import latest_checkpoint, load_checkpoint
from muzero.cli import main
from muzero.replay.store import load_directory

DOC = Path(__file__).resolve().parent.parent / "docs" / "extending.md"
MARK = "# example: nim"
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.MULTILINE | re.DOTALL)


def example_blocks(markdown: str, language: str) -> list[str]:
    """The bodies of the fenced `language` blocks whose first line is the example's mark."""
    return [
        body
        for lang, body in _FENCE.findall(markdown)
        if lang == language and body.splitlines()[:1] == [MARK]
    ]


@pytest.fixture
def nim(restored_registry) -> types.ModuleType:
    """The doc's Python blocks run as one module (not as __main__), which registers nim."""
    blocks = example_blocks(DOC.read_text(encoding="utf-8"), "python")
    assert len(blocks) == 2, "the kernel and the registration"
    module = types.ModuleType("nim_example")
    exec(compile("\n".join(blocks), f"{DOC}:{MARK}", "exec"), module.__dict__)
    return module


def test_example_blocks_are_the_marked_ones_golden():
    doc = (
        "text\n```python\n# example: nim\nx = 1\n```\n"
        "```python\ny = 2\n```\n"
        "```toml\n# example: nim\nseed = 0\n```\n"
        "```python\n# example: nim2\nz = 3\n```\n"
    )
    assert example_blocks(doc, "python") == ["# example: nim\nx = 1\n"]
    assert example_blocks(doc, "toml") == ["# example: nim\nseed = 0\n"]


def test_the_kernel_follows_the_vector_game_conventions(nim):
    game = games.make("nim", 2)
    assert isinstance(game, nim.Nim)
    assert isinstance(game, VectorGame) and isinstance(game, BoardVectorGame)
    assert game.observation().shape == (2, 11) and game.observation()[:, 10].all()
    # Game 0: 10 -> 8 -> 5 -> 4 -> 1 -> 0, the first player takes the last stone.
    # Game 1: 10 -> 7 -> 4 -> 1 -> 0, the second player does; then its action is not read.
    moves = [(1, 2), (2, 2), (0, 2), (2, 0), (0, 2)]
    rewards, dones = [], []
    for a, b in moves:
        reward, done = game.step(np.array([a, b]))
        rewards.append(reward.tolist())
        dones.append(done.tolist())
    assert rewards == [[0, 0], [0, 0], [0, 0], [0, 1], [1, 0]]
    assert dones == [[False, False], [False, False], [False, False], [False, True], [True, False]]
    assert game.history(0) == [1, 2, 0, 2, 0] and game.history(1) == [2, 2, 2, 0]
    assert game.is_over().all() and not game.legal_mask().any()
    assert game.to_play().tolist() == [1, 0]  # passed on after the final move
    game.reset(np.array([True, False]))
    assert game.legal_mask().tolist() == [[True, True, True], [False, False, False]]
    game.step(np.array([2, 0]))  # 10 -> 7
    game.step(np.array([2, 0]))  # 7 -> 4
    game.step(np.array([2, 0]))  # 4 -> 1
    with pytest.raises(ValueError, match="illegal action in nim: game 0: action 1"):
        game.step(np.array([1, 0]))  # takes 2 of 1
    assert game.legal_mask()[0].tolist() == [True, False, False] and game.history(0) == [2, 2, 2]
    assert "nim" in games.BOARD_GAMES and games.spec("nim").opponent_help() == "random"


def test_the_example_trains_and_plays_every_evaluation_game(nim, tmp_path, capsys):
    [config] = example_blocks(DOC.read_text(encoding="utf-8"), "toml")
    (tmp_path / "nim.toml").write_text(config)
    run_dir = tmp_path / "runs" / "nim"
    small = [
        "training.training_steps=10",
        "training.checkpoint_interval=5",
        "training.batch_size=16",
        "training.min_replay_positions=40",
        "training.log_interval_seconds=0",
        "search.num_simulations=4",
        "selfplay.games_per_actor=16",
    ]
    overrides = [arg for item in small for arg in ("--set", item)]
    train = ["train", str(tmp_path / "nim.toml"), "--run-dir", str(run_dir), "--sync"]
    assert main([*train, *overrides]) == 0
    assert load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["step"] == 10
    records, warnings = load_directory(run_dir / "replay")
    assert records and not warnings
    for record in records:
        # A whole game of nim: its moves take the 10 stones, the last mover wins.
        assert record.game == "nim" and int((record.actions + 1).sum()) == 10
        assert record.rewards[-1] == 1.0 and not record.rewards[:-1].any()

    capsys.readouterr()
    assert main(["evaluate", str(run_dir), "--opponent", "random", "--games", "6", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["opponent"] == "random" and result["step"] == 10
    for seat in ("first", "second"):
        assert sum(result[f"{seat}_{o}"] for o in ("wins", "draws", "losses")) == 6
        assert result[f"{seat}_draws"] == 0  # nim has no draws
