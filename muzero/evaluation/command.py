"""The evaluation commands: `muzero evaluate`, `muzero league` and `muzero play`.

Each is a pair: `add_*_arguments(parser)` builds its parser, `run_*(args) -> int` runs it. This
module imports nothing heavy at the top (torch, the games), so that building every parser for
`muzero --help` stays fast; the work is done by `agent`, `matches`, `league` and `play`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from muzero.config import ConfigError

if TYPE_CHECKING:
    from muzero.evaluation.agent import Agent


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    """The `muzero evaluate` arguments."""
    parser.add_argument("checkpoint", help="a checkpoint file or a run directory (its latest)")
    parser.add_argument(
        "--opponent",
        default="random",
        help="random, perfect (tictactoe), alphabeta:DEPTH (connect_four), mcts:SIMS, "
        "or another checkpoint (default random)",
    )
    parser.add_argument("--games", type=int, default=100, help="games per seat (default 100)")
    parser.add_argument(
        "--episodes", type=int, default=20, help="single-agent games: episodes (default 20)"
    )
    parser.add_argument(
        "--num-simulations", type=int, default=None, help="the agent's search budget"
    )
    parser.add_argument(
        "--opponent-simulations", type=int, default=None, help="an opponent checkpoint's budget"
    )
    parser.add_argument(
        "--raw-policy", action="store_true", help="single-agent games: act on f's policy, no search"
    )
    parser.add_argument(
        "--live-weights",
        action="store_true",
        help="play the weights self-play used, not the run's average (training.ema_decay)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="one JSON object instead of the table")


def _is_checkpoint(spec: str) -> bool:
    return spec.endswith(".pt") or Path(spec).exists()


def run_evaluate(args: argparse.Namespace) -> int:
    """Run `muzero evaluate`: both seats against an opponent, or episode returns (single agent)."""
    from muzero.evaluation.agent import load_agent
    from muzero.evaluation.matches import OpponentPlayer, SearchPlayer, evaluate_seats
    from muzero.runtime import configure_torch

    configure_torch()
    agent = load_agent(args.checkpoint, seed=args.seed, averaged=not args.live_weights)
    if not agent.two_player:
        return _evaluate_episodes(agent, args)
    me = SearchPlayer(agent.search, agent.name, args.num_simulations)
    if _is_checkpoint(args.opponent):
        other = load_agent(
            args.opponent, game=agent.game, seed=args.seed, averaged=not args.live_weights
        )
        name = other.name if other.name != agent.name else f"{args.opponent} (opponent)"
        opponent = SearchPlayer(other.search, name, args.opponent_simulations)
    else:
        try:
            opponent = OpponentPlayer(args.opponent, agent.game)
        except ValueError as e:
            raise ConfigError(f"--opponent: {e}") from None
    result = evaluate_seats(me, opponent, agent.game, args.games, args.seed)
    if args.json:
        print(
            json.dumps(
                {
                    "checkpoint": agent.path,
                    "step": agent.step,
                    "averaged": agent.averaged,
                    **result.as_dict(),
                }
            )
        )
    else:
        weights = ", averaged weights" if agent.averaged else ""
        print(
            f"{agent.path} (step {agent.step}{weights}), {args.games} games per seat, "
            f"seed {args.seed}"
        )
        print(result.table())
    return 0


def _evaluate_episodes(agent: Agent, args: argparse.Namespace) -> int:
    """Single-agent games: the return of `args.episodes` episodes, with a bootstrap interval."""
    import numpy as np

    from muzero.evaluation.matches import evaluate_agent_episodes
    from muzero.evaluation.stats import return_summary

    returns = evaluate_agent_episodes(
        agent, args.episodes, args.seed, args.num_simulations, raw_policy=args.raw_policy
    )
    summary = return_summary(returns, np.random.default_rng(args.seed))
    mode = "raw policy (no search)" if args.raw_policy else "search"
    if agent.averaged:
        mode += ", averaged weights"
    if args.json:
        print(json.dumps({"checkpoint": agent.path, "step": agent.step, "mode": mode, **summary}))
    else:
        print(f"{agent.path} (step {agent.step}), {mode}, {summary['episodes']} episodes")
        print(
            f"return: mean {summary['mean']:.2f} [95% bootstrap {summary['ci95_low']:.2f}, "
            f"{summary['ci95_high']:.2f}], median {summary['median']:.2f}, "
            f"std {summary['std']:.2f}, min {summary['min']:.2f}, max {summary['max']:.2f}"
        )
    return 0


def add_league_arguments(parser: argparse.ArgumentParser) -> None:
    """The `muzero league` arguments."""
    parser.add_argument("run_dir", help="a training run directory")
    parser.add_argument(
        "--anchors",
        default="random,mcts:100",
        help="fixed players besides the checkpoints, comma-separated (random is always one)",
    )
    parser.add_argument("--games", type=int, default=20, help="games per pair and seat")
    parser.add_argument(
        "--max-checkpoints",
        type=int,
        default=8,
        help="evenly spaced checkpoints, last kept; 0: all",
    )
    parser.add_argument("--num-simulations", type=int, default=None)
    parser.add_argument(
        "--sample-moves",
        type=int,
        default=1,
        help="opening moves each checkpoint samples from its search policy (varies the games)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--plot", default=None, help="PNG path (default RUN_DIR/league/ratings.png)"
    )
    parser.add_argument("--json", action="store_true")


def run_league(args: argparse.Namespace) -> int:
    """Run `muzero league`: rate the run's checkpoints and the anchors, print and plot them."""
    from muzero.checkpoint import CheckpointError
    from muzero.evaluation import league
    from muzero.runtime import configure_torch

    configure_torch()
    anchors = [a for a in args.anchors.split(",") if a]
    settings = league.LeagueSettings(args.games, args.num_simulations, args.sample_moves, args.seed)
    run_dir = Path(args.run_dir)

    def progress(line: str) -> None:
        print(f"\r{line[:100]:<100}", end="", file=sys.stderr, flush=True)

    try:
        result = league.run_league(run_dir, anchors, settings, args.max_checkpoints, progress)
    except ValueError as e:
        if isinstance(e, (ConfigError, CheckpointError)):
            raise
        raise ConfigError(f"league: {e}") from None
    print(file=sys.stderr)
    plot = Path(args.plot) if args.plot else run_dir / "league" / "ratings.png"
    league.plot_league(result, plot, title=f"{run_dir.name} league")
    if args.json:
        print(json.dumps({**result.as_dict(), "plot": str(plot)}))
    else:
        print(result.table())
        print(f"{result.played} new games played; plot: {plot}")
    return 0


def add_play_arguments(parser: argparse.ArgumentParser) -> None:
    """The `muzero play` arguments."""
    parser.add_argument("checkpoint", help="a checkpoint file or a run directory (its latest)")
    parser.add_argument("--second", action="store_true", help="let the agent move first")
    parser.add_argument("--num-simulations", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)


def run_play(args: argparse.Namespace) -> int:
    """Run `muzero play`: games against the checkpoint in the terminal, seats swapped each game."""
    from muzero.evaluation.agent import load_agent
    from muzero.evaluation.play import play_game
    from muzero.runtime import configure_torch

    configure_torch()
    agent = load_agent(args.checkpoint, seed=args.seed)
    seat = 1 if args.second else 0
    while True:
        outcome = play_game(agent, seat, num_simulations=args.num_simulations)
        if outcome is None:
            return 0
        try:
            again = input("play again? [y/N] ").strip().lower()
        except EOFError:
            return 0
        if again not in ("y", "yes"):
            return 0
        seat = 1 - seat
