"""Self-play throughput on one core: a fixed untrained network, B games in lockstep.

Usage: python scripts/bench_selfplay.py [--config configs/tictactoe.toml] [--games 2000]
           [--set selfplay.games_per_actor=256] [--repeats 3]
The last line of output is one JSON object (`games_per_s`, `moves_per_s`, ...).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

import games
from muzero.benchmarking import print_result
from muzero.config import load_config
from muzero.networks import MuZeroNetwork
from muzero.networks.inference import NetworkSearch
from muzero.runtime import configure_torch
from muzero.training.selfplay import SelfPlayActor


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/tictactoe.toml")
    parser.add_argument("--games", type=int, default=2000, help="games per timed run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    configure_torch()
    config = load_config(args.config, args.set)
    torch.manual_seed(config.seed)
    game = games.make(config.game.name, num_envs=config.selfplay.games_per_actor, seed=config.seed)
    network = MuZeroNetwork(game.observation_shape, game.num_actions, config.network)
    search = NetworkSearch(network, config.search, config.game.discount, game.num_players == 2)
    actor = SelfPlayActor(game, search, config, np.random.default_rng(config.seed))
    actor.play_games(game.num_envs)  # warm-up: compiles the search
    game_rates, move_rates = [], []
    for _ in range(args.repeats):
        moves_before = actor.moves_played
        start = time.perf_counter()
        finished = len(actor.play_games(args.games))
        elapsed = time.perf_counter() - start
        game_rates.append(finished / elapsed)
        move_rates.append((actor.moves_played - moves_before) / elapsed)
    result = {
        "config": config.name,
        "games_per_actor": game.num_envs,
        "num_simulations": config.search.num_simulations,
        "algorithm": config.search.algorithm,
        "games_per_s": statistics.median(game_rates),
        "moves_per_s": statistics.median(move_rates),
    }
    print(
        f"{config.name}: B={game.num_envs}, {config.search.algorithm} "
        f"{config.search.num_simulations} sims: {result['games_per_s']:.0f} games/s, "
        f"{result['moves_per_s']:.0f} moves/s (runs: "
        f"{', '.join(f'{r:.0f}' for r in game_rates)} games/s)"
    )
    print_result(result)


if __name__ == "__main__":
    main()
