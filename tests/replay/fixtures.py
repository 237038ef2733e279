"""Games for the log tools' tests, written with GameWriter (no training)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import games
from muzero.replay.records import GameRecord
from muzero.replay.store import GameWriter

CONFIG_TOML = '[game]\nname = "tictactoe"\ndiscount = 1.0\n\n[replay]\ntd_steps = 0\n'


def tictactoe_game(
    actions: list[int], game_id: str, created: float = 1_700_000_000.0, checkpoint_step: int = 0
) -> GameRecord:
    """A legal tic-tac-toe game from its moves; the search put half its mass on the move played
    and spread the rest over the other legal moves; root value nu_t = 0.25 * (t % 4) - 0.5."""
    game = games.make("tictactoe", 1)
    obs, rewards, to_play, legal, policy = [], [], [], [], []
    for a in actions:
        mask = game.legal_mask()[0]
        obs.append(game.observation()[0])
        to_play.append(game.to_play()[0])
        legal.append(mask)
        others = mask.copy()
        others[a] = False
        p = np.where(others, 0.5 / max(others.sum(), 1), 0.0).astype(np.float32)
        p[a] = 0.5 if others.any() else 1.0
        policy.append(p)
        reward, _ = game.step(np.array([a]))
        rewards.append(reward[0])
    steps = len(actions)
    return GameRecord(
        observations=np.array(obs),
        actions=np.array(actions, np.int64),
        rewards=np.array(rewards, np.float32),
        to_play=np.array(to_play, np.int8),
        legal_masks=np.array(legal),
        root_values=(0.25 * (np.arange(steps) % 4) - 0.5).astype(np.float32),
        policy_targets=np.array(policy, np.float32),
        game_id=game_id,
        game="tictactoe",
        seed=1,
        checkpoint_step=checkpoint_step,
        terminated=True,
        created=created,
    )


# x wins down the first display column; o wins; a draw.
X_WINS = [0, 3, 1, 4, 2]
O_WINS = [4, 0, 8, 1, 6, 2]
DRAW = [0, 4, 8, 1, 7, 6, 2, 5, 3]


def three_games() -> list[GameRecord]:
    """x wins (5 moves), o wins (6), a draw (9), finished one second apart."""
    return [
        tictactoe_game(X_WINS, "a0-0", 1_700_000_000.0, 100),
        tictactoe_game(O_WINS, "a0-1", 1_700_000_001.0, 200),
        tictactoe_game(DRAW, "a0-2", 1_700_000_002.0, 300),
    ]


def image_game(steps: int) -> GameRecord:
    """A MinAtar-like game: [4, 10, 10] bool planes, plane 1 set at pixel (0, 0)."""
    record = tictactoe_game(X_WINS[:steps], "img")
    obs = np.zeros((steps, 4, 10, 10), np.bool_)
    obs[:, 1, 0, 0] = True
    obs[:, 3, 5, 5] = True
    record.observations = obs
    record.game = "minatar"
    record.to_play[:] = 0
    return record


def write_run(root: Path, records: list[GameRecord], **kwargs) -> Path:
    """A run directory whose replay/ holds ``records`` in one finished segment."""
    replay = root / "replay"
    replay.mkdir(parents=True, exist_ok=True)
    with GameWriter(replay, "a0", {"config": CONFIG_TOML}, **kwargs) as writer:
        for record in records:
            writer.write(record)
    return root
