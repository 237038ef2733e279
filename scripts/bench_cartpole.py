"""CartPole-v1 from scratch to the 500-step cap: wall time until 20 greedy episodes average 500.

Trains with `muzero train CONFIG` (the README's command, asynchronous by default) in a fresh run
directory for at most `--max-seconds`, with the run's own evaluation switched off so that it
does not steal CPU from training. Afterwards every checkpoint, in order, plays `--episodes`
episodes with greedy search (temperature 0, no noise); its time is its file's modification time
minus the training start. The first checkpoint whose mean return is 500 gives `seconds_to_500`:
with its averaged weights where the run kept them (`training.ema_decay`), and then, scoring the
same checkpoints again with their live weights (those self-play used), `live_seconds_to_500`.

Usage: python scripts/bench_cartpole.py [--config configs/cartpole.toml] [--max-seconds 300]
           [--sync] [--set KEY=VALUE ...]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from muzero.benchmarking import checkpoints_with_times, first_at_cap, print_result, train_for
from muzero.checkpoint import evaluation_state, load_checkpoint
from muzero.config import load_config
from muzero.environment import build_network, make_game
from muzero.evaluation.matches import evaluate_episodes
from muzero.networks.inference import NetworkSearch
from muzero.runtime import configure_torch

TARGET = 500.0


def reaches_cap(search: NetworkSearch, game, rng: np.random.Generator) -> tuple[bool, int]:
    """Play one greedy episode in each of the B games; stop at the first that falls short.

    A mean of 500 needs every episode at the cap, so one short episode decides; returns
    (all reached 500, steps played).
    """
    game.reset()
    for step in range(int(TARGET)):
        result = search.run(game.observation(), game.legal_mask(), rng, 0.0, add_noise=False)
        _, done = game.step(result.action)
        if (done & ~game.truncated()).any():
            return False, step + 1
    return bool(game.is_over().all()), int(TARGET)


def score_checkpoint(
    path: Path, config, episodes: int, seed: int, full: bool, averaged: bool = True
) -> dict:
    """With `full`, mean/min/max return of `episodes` greedy episodes; else only whether all of
    them reach the cap (stopping at the first that does not). `averaged`: play the averaged
    weights where the checkpoint has them, else the live ones."""
    payload = load_checkpoint(path)
    network, _ = build_network(config)
    network.load_state_dict(evaluation_state(payload, averaged))
    search = NetworkSearch(network, config.search, config.game.discount, two_player=False)
    game = make_game(config, num_envs=episodes, seed=seed, evaluation=True)
    rng = np.random.default_rng(seed)
    row: dict = {"step": int(payload["step"])}
    if full:
        returns = evaluate_episodes(search, game, episodes, rng)
        row |= {
            "mean_return": float(returns.mean()),
            "min_return": float(returns.min()),
            "max_return": float(returns.max()),
        }
    else:
        ok, steps = reaches_cap(search, game, rng)
        row |= {"all_reach_500": ok, "steps_before_a_fall": steps}
        if ok:
            row["mean_return"] = TARGET
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/cartpole.toml")
    parser.add_argument("--max-seconds", type=float, default=300.0)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--sync", action="store_true")
    parser.add_argument("--run-dir", type=Path, default=None)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    configure_torch()
    run_dir, start, train_seconds = train_for(
        args.config, args.max_seconds, args.run_dir, args.sync, ["evaluation.games=0", *args.set]
    )
    config = load_config(run_dir / "config.toml")
    checkpoints = checkpoints_with_times(run_dir, start)
    seed = config.seed + 12345
    averaged = config.training.ema_decay > 0
    rows, hit = first_at_cap(
        checkpoints,
        lambda path: score_checkpoint(path, config, args.episodes, seed, full=False),
        "averaged" if averaged else "",
    )
    final = hit or {}
    if hit is None and checkpoints:
        final = score_checkpoint(checkpoints[-1][1], config, args.episodes, seed, full=True)
        print(json.dumps(final), file=sys.stderr)
    result = {
        "config": config.name,
        "mode": "sync" if args.sync else "async",
        "train_seconds": round(train_seconds, 1),
        "seconds_to_500": hit["seconds"] if hit else None,
        "step_at_500": hit["step"] if hit else None,
        "final_mean_return": final.get("mean_return"),
        "final_step": final.get("step"),
        "checkpoints_scored": len(rows),
        "run_dir": str(run_dir),
        "averaged": averaged,
    }
    if averaged:
        _, live = first_at_cap(
            checkpoints,
            lambda path: score_checkpoint(
                path, config, args.episodes, seed, full=False, averaged=False
            ),
            "live",
        )
        result["live_seconds_to_500"] = live["seconds"] if live else None
        result["live_step_at_500"] = live["step"] if live else None
    print_result(result)


if __name__ == "__main__":
    main()
