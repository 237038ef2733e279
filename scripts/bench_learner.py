"""Learner throughput: training steps per second at the config's batch size and K on one core.

Usage: python scripts/bench_learner.py [--config configs/tictactoe.toml] [--steps 200] [--repeats 3]
The last line of output is one JSON object (`samples_per_s`, `steps_per_s`, ...).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import games
from muzero.benchmarking import print_result
from muzero.config import load_config
from muzero.environment import build_network
from muzero.replay.records import GameRecord
from muzero.runtime import configure_torch
from muzero.training.learner import Learner, sample_batch
from muzero.training.trainer import make_buffer


def random_games(game_name: str, num_games: int, seed: int) -> list[GameRecord]:
    """Uniformly random games with uniform policy targets: realistic shapes for the learner."""
    rng = np.random.default_rng(seed)
    game = games.make(game_name, num_envs=num_games, seed=seed)
    steps = []
    alive = np.ones(num_games, bool)
    while alive.any():
        obs, legal, to_play = game.observation(), game.legal_mask(), game.to_play()
        scores = rng.random(legal.shape) * legal
        action = scores.argmax(1)
        reward, done = game.step(action)
        steps.append((obs, action, reward, to_play, legal, alive.copy()))
        alive &= ~done
    records = []
    for b in range(num_games):
        rows = [s for s in steps if s[5][b]]
        legal = np.stack([s[4][b] for s in rows])
        records.append(
            GameRecord(
                observations=np.stack([s[0][b] for s in rows]),
                actions=np.array([s[1][b] for s in rows], np.int64),
                rewards=np.array([s[2][b] for s in rows], np.float32),
                to_play=np.array([s[3][b] for s in rows], np.int8),
                legal_masks=legal,
                root_values=np.zeros(len(rows), np.float32),
                policy_targets=(legal / legal.sum(1, keepdims=True)).astype(np.float32),
                game=game_name,
            )
        )
    return records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/tictactoe.toml")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    configure_torch()
    config = load_config(args.config, args.set)
    network, probe = build_network(config)
    learner = Learner(network, config.training)
    buffer = make_buffer(config, probe)
    for record in random_games(config.game.name, 500, seed=0):
        buffer.add(record)
    rng = np.random.default_rng(0)
    t = config.training
    for _ in range(10):  # warm-up
        learner.train_step(sample_batch(buffer, t, rng))
    rates = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        for _ in range(args.steps):
            learner.train_step(sample_batch(buffer, t, rng))
        rates.append(args.steps / (time.perf_counter() - start))
    steps_per_s = statistics.median(rates)
    print(
        f"{config.name}: batch {t.batch_size}, K={t.num_unroll_steps}, "
        f"{sum(p.numel() for p in network.parameters())} parameters: "
        f"{steps_per_s:.1f} steps/s (runs: {', '.join(f'{r:.1f}' for r in rates)})"
    )
    print_result(
        {
            "config": config.name,
            "batch_size": t.batch_size,
            "num_unroll_steps": t.num_unroll_steps,
            "steps_per_s": steps_per_s,
            "samples_per_s": steps_per_s * t.batch_size,
        }
    )


if __name__ == "__main__":
    main()
