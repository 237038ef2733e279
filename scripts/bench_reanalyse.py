"""Reanalyse throughput on one core: positions searched again per second, against the positions
per second one self-play actor produces with the same network and search.

For each config, batches are sampled with every sample chosen for reanalyse
(`replay.reanalyse_fraction = 1`) from a buffer of uniformly random games, and the learner's
batched reanalyse search (`muzero.training.learner.reanalyse_targets`, the actors' search
settings) runs from every real unroll position of each batch: `reanalyse_positions_per_s`. One
self-play actor (`games_per_actor` games in lockstep) plays for as long: `actor_positions_per_s`,
the moves it makes. `ratio` is the first over the second: the actor cores that one reanalysing
core keeps pace with. Under `replay.reanalyse_fraction` f the learner searches about f x (K + 1)
positions per sample.

Usage: python scripts/bench_reanalyse.py [--configs configs/tictactoe.toml ...] [--seconds 5]
    [--repeats 3] [--set KEY=VALUE ...]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from bench_learner import random_games

from muzero.benchmarking import print_result, rate_per_second
from muzero.config import load_config
from muzero.environment import build_network
from muzero.runtime import configure_torch
from muzero.training.actors import make_selfplay_actor
from muzero.training.learner import reanalyse_targets, sample_batch
from muzero.training.trainer import make_buffer, make_reanalyse

DEFAULT_CONFIGS = [
    "configs/tictactoe.toml",
    "configs/minatar_breakout.toml",
    "configs/atari_small.toml",
]


def measure(path: str, overrides: list[str], seconds: float, repeats: int) -> dict:
    """Reanalysed and self-play positions per second for the config at `path`."""
    config = load_config(path, [*overrides, "replay.reanalyse_fraction=1.0"])
    torch.manual_seed(config.seed)
    network, probe = build_network(config)
    network.eval()
    buffer = make_buffer(config, probe)
    board = probe.num_players == 2
    for record in random_games(config, 300 if board else 8, seed=0):
        buffer.add(record)
    reanalyse = make_reanalyse(config, probe)
    assert reanalyse is not None
    search = reanalyse.searcher(network, "cpu")
    rng = np.random.default_rng(0)
    training = config.training

    def reanalyse_batch() -> int:
        batch = sample_batch(buffer, training, rng)
        return reanalyse_targets(search, batch, reanalyse.rng, reanalyse.add_noise)[1]

    reanalyse_batch()  # warm-up: compiles the search
    reanalysed = rate_per_second(reanalyse_batch, seconds, repeats)
    actor = make_selfplay_actor(config, network, config.seed, "bench")

    def move() -> int:
        actor.play_move()
        return actor.game.num_envs

    move()
    produced = rate_per_second(move, seconds, repeats)
    return {
        "config": config.name,
        "batch_size": training.batch_size,
        "num_unroll_steps": training.num_unroll_steps,
        "num_simulations": config.search.num_simulations,
        "games_per_actor": config.selfplay.games_per_actor,
        "reanalyse_positions_per_s": round(reanalysed, 1),
        "actor_positions_per_s": round(produced, 1),
        "ratio": round(reanalysed / produced, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=DEFAULT_CONFIGS)
    parser.add_argument("--seconds", type=float, default=5.0, help="per timed run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    configure_torch()
    rows = []
    for path in args.configs:
        row = measure(path, args.set, args.seconds, args.repeats)
        rows.append(row)
        print(
            f"{row['config']}: {row['reanalyse_positions_per_s']:.0f} positions/s reanalysed, "
            f"{row['actor_positions_per_s']:.0f} from one actor ({row['ratio']:.2f}x); "
            f"{row['num_simulations']} simulations",
            flush=True,
        )
    print_result({"rows": rows})


if __name__ == "__main__":
    main()
