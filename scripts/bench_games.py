"""Env moves/s per game and backend: `python scripts/bench_games.py [--envs 256] [--seconds 2]`.

Each iteration reads the observation and legal mask, plays uniformly random legal moves in all
B games and resets the finished ones, as a self-play actor would; only the env calls are timed
(not the random move choice). Prints one JSON line per (game, backend), then a summary line.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import games


def moves_per_second(name: str, backend: str, num_envs: int, seconds: float, seed: int = 0) -> dict:
    """Return {"game", "backend", "envs", "moves", "seconds", "moves_per_s"} for one setting."""
    game = games.make(name, num_envs, seed=seed, backend=backend)
    rng = np.random.default_rng(seed)
    moves = 0
    env_time = 0.0
    wall_start = time.perf_counter()
    while time.perf_counter() - wall_start < seconds:
        t0 = time.perf_counter()
        game.observation()
        mask = game.legal_mask()
        t1 = time.perf_counter()
        actions = np.where(mask, rng.random(mask.shape), -1.0).argmax(1)
        t2 = time.perf_counter()
        _, done = game.step(actions)
        game.reset(done)
        t3 = time.perf_counter()
        env_time += (t1 - t0) + (t3 - t2)
        moves += int(mask.any(1).sum())
    return {
        "game": name,
        "backend": backend,
        "envs": num_envs,
        "moves": moves,
        "seconds": round(env_time, 4),
        "moves_per_s": round(moves / env_time),
    }


def main() -> None:
    """Run the benchmark for tic-tac-toe and connect four on both backends."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--seconds", type=float, default=2.0)
    args = parser.parse_args()
    summary = {}
    for name in ("tictactoe", "connect_four"):
        for backend in ("fast", "pettingzoo"):
            row = moves_per_second(name, backend, args.envs, args.seconds)
            print(json.dumps(row))
            summary[f"{name}/{backend}"] = row["moves_per_s"]
    print(json.dumps({"envs": args.envs, "moves_per_s": summary}))


if __name__ == "__main__":
    main()
