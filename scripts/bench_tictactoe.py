"""Tic-tac-toe from scratch to perfect play: wall time until no losses against a perfect player.

Trains with `muzero train CONFIG` (the README's command, asynchronous by default) in a fresh run
directory for at most `--max-seconds`, then scores every checkpoint it wrote. A checkpoint's time
is its file's modification time minus the training start, so evaluation does not steal CPU from
training. Each checkpoint, acting greedily with its search, plays 100 games as first and 100 as
second player against the perfect minimax player (uniform among optimal moves); the first one
with no loss gives `seconds_to_perfect`; the first with no loss and an optimal-move rate of at
least 0.99 gives `seconds_to_target`. `--alphazero` runs the same benchmark on
configs/tictactoe_alphazero.toml: the search over the true rules instead of the learned model.

Usage: python scripts/bench_tictactoe.py [--config configs/tictactoe.toml | --alphazero]
           [--max-seconds 300] [--sync] [--set KEY=VALUE ...]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from muzero.benchmarking import checkpoints_with_times, print_result, train_for
from muzero.checkpoint import evaluation_state, load_checkpoint
from muzero.config import load_config
from muzero.environment import build_network, make_search
from muzero.evaluation.matches import evaluate_both_seats, tictactoe_optimal_move_rate
from muzero.runtime import configure_torch

# The second target: a perfect checkpoint that also keeps the game-theoretic value in
# this share of the reachable positions gives `seconds_to_target`.
TARGET_OPTIMAL_MOVE_RATE = 0.99


def score_checkpoint(path: Path, config, games_per_seat: int, seed: int) -> dict:
    """Perfect-player and random-player results and the optimal-move rate of one checkpoint."""
    payload = load_checkpoint(path)
    network, _ = build_network(config)
    network.load_state_dict(evaluation_state(payload))
    search = make_search(config, network)
    rng = np.random.default_rng(seed)
    out = {"step": int(payload["step"])}
    for name in ("perfect", "random"):
        r = evaluate_both_seats(search, "tictactoe", name, games_per_seat, seed)
        for seat in ("first", "second"):
            out[f"{name}_{seat}"] = [r[f"{seat}_wins"], r[f"{seat}_draws"], r[f"{seat}_losses"]]
    out["optimal_move_rate"] = tictactoe_optimal_move_rate(search, rng)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=None, help="default configs/tictactoe.toml")
    parser.add_argument(
        "--alphazero", action="store_true", help="configs/tictactoe_alphazero.toml (true rules)"
    )
    parser.add_argument("--max-seconds", type=float, default=300.0)
    parser.add_argument("--games", type=int, default=100, help="games per seat")
    parser.add_argument("--sync", action="store_true")
    parser.add_argument("--run-dir", type=Path, default=None)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    if args.alphazero and args.config:
        parser.error("--alphazero picks configs/tictactoe_alphazero.toml: give it or --config")
    config_path = args.config or (
        "configs/tictactoe_alphazero.toml" if args.alphazero else "configs/tictactoe.toml"
    )
    configure_torch()
    # The run's own evaluation is off: this script scores every checkpoint afterwards, and
    # evaluating inside the learner process would take CPU from training.
    run_dir, start, train_seconds = train_for(
        config_path, args.max_seconds, args.run_dir, args.sync, ["evaluation.games=0", *args.set]
    )
    config = load_config(run_dir / "config.toml")
    seconds_to_perfect = seconds_to_target = None
    rows, perfect_row, target_row = [], None, None
    for seconds, path in checkpoints_with_times(run_dir, start):
        row = score_checkpoint(path, config, args.games, seed=config.seed)
        row["seconds"] = round(seconds, 1)
        rows.append(row)
        print(json.dumps(row), file=sys.stderr)
        perfect = row["perfect_first"][2] == 0 and row["perfect_second"][2] == 0
        if perfect_row is None and perfect:
            perfect_row, seconds_to_perfect = row, row["seconds"]
        if target_row is None and perfect and row["optimal_move_rate"] >= TARGET_OPTIMAL_MOVE_RATE:
            target_row, seconds_to_target = row, row["seconds"]
    final = rows[-1] if rows else {}
    best = perfect_row or final
    result = {
        "config": config.name,
        "model": config.search.model,
        "mode": "sync" if args.sync else "async",
        "train_seconds": round(train_seconds, 1),
        "seconds_to_perfect": seconds_to_perfect,
        "step_at_perfect": perfect_row["step"] if perfect_row else None,
        "seconds_to_target": seconds_to_target,
        "step_at_target": target_row["step"] if target_row else None,
        "optimal_move_rate": best.get("optimal_move_rate"),
        "wins_vs_random_first": best.get("random_first", [None])[0],
        "wins_vs_random_second": best.get("random_second", [None])[0],
        "final_step": final.get("step"),
        "final_perfect_losses": (final["perfect_first"][2] + final["perfect_second"][2])
        if final
        else None,
        "final_optimal_move_rate": final.get("optimal_move_rate"),
        "run_dir": str(run_dir),
    }
    print_result(result)


if __name__ == "__main__":
    main()
