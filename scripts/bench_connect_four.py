"""Connect four from scratch against OpenSpiel's MCTS bot: win rate after a wall-time budget.

Trains with `muzero train configs/connect_four.toml` (asynchronous, as the README runs it) for
`--minutes`, then scores checkpoints written at every `--every` minutes of training (by file
modification time, so scoring does not steal CPU from training) against `mcts:1000` (UCT with
random rollouts, 1000 simulations a move), `--games` games in each seat, greedy search, no noise.
`win_rate_vs_mcts1000` counts both seats together with a draw as one half. `minutes` is the
training time of the first checkpoint that reached `--target`, or of the last one scored.

`--simulations` sets the agent's search budget when scoring (default: the config's).
`--alphazero` runs the same benchmark on configs/connect_four_alphazero.toml: the search over the
true rules instead of the learned model, so the two win rates compare a learned model with the
real one on equal wall time.

Usage: python scripts/bench_connect_four.py [--minutes 120] [--every 10] [--games 50]
           [--simulations N] [--config configs/connect_four.toml | --alphazero]
           [--set KEY=VALUE ...]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from muzero.benchmarking import checkpoints_with_times, print_result, train_for
from muzero.config import load_config
from muzero.evaluation.agent import load_agent
from muzero.evaluation.matches import OpponentPlayer, SearchPlayer, evaluate_seats
from muzero.runtime import configure_torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=None, help="default configs/connect_four.toml")
    parser.add_argument(
        "--alphazero", action="store_true", help="configs/connect_four_alphazero.toml (true rules)"
    )
    parser.add_argument("--minutes", type=float, default=120.0)
    parser.add_argument("--every", type=float, default=10.0, help="minutes between scored points")
    parser.add_argument("--games", type=int, default=50, help="games per seat")
    parser.add_argument("--opponent", default="mcts:1000")
    parser.add_argument("--target", type=float, default=0.9)
    parser.add_argument(
        "--simulations", type=int, default=None, help="search budget when scoring (default: config)"
    )
    parser.add_argument("--run-dir", type=Path, default=None)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    if args.alphazero and args.config:
        parser.error("--alphazero picks configs/connect_four_alphazero.toml: give it or --config")
    config = args.config or (
        "configs/connect_four_alphazero.toml" if args.alphazero else "configs/connect_four.toml"
    )
    configure_torch()
    run_dir, start, train_seconds = train_for(
        config, args.minutes * 60, args.run_dir, False, args.set
    )
    timed = checkpoints_with_times(run_dir, start)
    # The last checkpoint written by each mark (every `--every` minutes), and the final one.
    picks: dict[float, tuple[float, Path]] = {}
    for seconds, path in timed:
        mark = min(-(-seconds // (args.every * 60)) * args.every, args.minutes)
        picks[mark] = (seconds, path)
    if timed:
        picks[float("inf")] = timed[-1]
    opponent = OpponentPlayer(args.opponent, "connect_four")
    reached, last, scored = None, None, set()
    for _, (seconds, path) in sorted(picks.items()):
        if path in scored:
            continue
        scored.add(path)
        agent = load_agent(path)
        simulations = args.simulations or agent.search.config.num_simulations
        result = evaluate_seats(
            SearchPlayer(agent.search, path.name, simulations),
            opponent,
            "connect_four",
            args.games,
            seed=0,
        )
        last = {
            "minutes": round(seconds / 60, 2),
            "step": agent.step,
            "win_rate": result.score,
            "simulations": simulations,
            **{k: v for k, v in result.as_dict().items() if not k.endswith("ci95")},
        }
        print(json.dumps(last), file=sys.stderr)
        if reached is None and result.score >= args.target:
            reached = last
    best = reached or last or {}
    print_result(
        {
            "config": config,
            "model": load_config(run_dir / "config.toml").search.model,
            "opponent": args.opponent,
            "train_minutes": round(train_seconds / 60, 2),
            "minutes": best.get("minutes"),
            "win_rate_vs_mcts1000": best.get("win_rate"),
            "reached_target": reached is not None,
            "step": best.get("step"),
            "games_per_seat": args.games,
            "simulations": best.get("simulations"),
            "run_dir": str(run_dir),
        }
    )


if __name__ == "__main__":
    main()
