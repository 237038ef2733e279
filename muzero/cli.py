"""The `muzero` command line: train, evaluate, league, play and replay."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from muzero.checkpoint import CheckpointError
from muzero.config import ConfigError, load_config


def _train(args: argparse.Namespace) -> int:
    from muzero.training.run import run_training  # heavy imports only when training

    overrides = list(args.set or [])
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.resume is not None:
        if args.config is not None:
            raise ConfigError("give either CONFIG or --resume RUN_DIR, not both")
        run_training(None, sync=args.sync, resume=Path(args.resume), overrides=overrides)
        return 0
    if args.config is None:
        raise ConfigError("missing CONFIG: e.g. `muzero train configs/tictactoe.toml`")
    config = load_config(args.config, overrides)
    run_training(config, run_dir=args.run_dir, sync=args.sync)
    return 0


def _is_checkpoint(spec: str) -> bool:
    return spec.endswith(".pt") or Path(spec).exists()


def _evaluate(args: argparse.Namespace) -> int:
    import json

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


def _evaluate_episodes(agent, args: argparse.Namespace) -> int:
    import json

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


def _league(args: argparse.Namespace) -> int:
    import json
    import sys

    from muzero.evaluation.league import LeagueSettings, plot_league, run_league
    from muzero.runtime import configure_torch

    configure_torch()
    anchors = [a for a in args.anchors.split(",") if a]
    settings = LeagueSettings(args.games, args.num_simulations, args.sample_moves, args.seed)
    run_dir = Path(args.run_dir)

    def progress(line: str) -> None:
        print(f"\r{line[:100]:<100}", end="", file=sys.stderr, flush=True)

    try:
        result = run_league(run_dir, anchors, settings, args.max_checkpoints, progress)
    except ValueError as e:
        if isinstance(e, (ConfigError, CheckpointError)):
            raise
        raise ConfigError(f"league: {e}") from None
    print(file=sys.stderr)
    plot = Path(args.plot) if args.plot else run_dir / "league" / "ratings.png"
    plot_league(result, plot, title=f"{run_dir.name} league")
    if args.json:
        print(json.dumps({**result.as_dict(), "plot": str(plot)}))
    else:
        print(result.table())
        print(f"{result.played} new games played; plot: {plot}")
    return 0


def _play(args: argparse.Namespace) -> int:
    from muzero.evaluation.agent import load_agent
    from muzero.evaluation.play import play_session
    from muzero.runtime import configure_torch

    configure_torch()
    agent = load_agent(args.checkpoint, seed=args.seed)
    seat = 1 if args.second else 0
    while True:
        outcome = play_session(agent, seat, num_simulations=args.num_simulations)
        if outcome is None:
            return 0
        try:
            again = input("play again? [y/N] ").strip().lower()
        except EOFError:
            return 0
        if again not in ("y", "yes"):
            return 0
        seat = 1 - seat


class _ReplayUsageError(ValueError):
    """A `muzero replay` option that cannot be used as given."""


def _replay(args: argparse.Namespace) -> int:
    """`muzero replay`: list games, step through one, export it, diagnose a model on it."""
    from muzero.replay.store import StoreError

    try:
        return _replay_run(args)
    except (StoreError, _ReplayUsageError) as e:
        print(f"muzero: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader (e.g. `| head`) has gone: stop quietly, without a second error at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _replay_run(args: argparse.Namespace) -> int:
    import math

    from muzero.replay import viewer

    out, err = sys.stdout, sys.stderr
    if args.outcome is not None:
        try:
            viewer.parse_outcome(args.outcome)
        except ValueError as e:
            raise _ReplayUsageError(str(e)) from None
    if args.depth is not None and args.depth < 1:
        raise _ReplayUsageError(f"--depth {args.depth}: unroll at least 1 step")
    if args.export and Path(args.export).suffix.lower() not in (".gif", ".mcap"):
        raise _ReplayUsageError(f"--export {args.export}: the file must end in .gif or .mcap")
    if args.follow:
        on_game = None
        if args.play is not None:

            def on_game(entry: viewer.Entry) -> None:
                viewer.play(viewer.GameView.build(entry.record), out, args.play)

        viewer.follow(
            args.path,
            out,
            err,
            poll_seconds=args.poll,
            max_games=args.max_games,
            timeout=args.timeout,
            show_existing=args.last or 0,
            on_game=on_game,
        )
        return 0
    catalog = viewer.open_logs(args.path)
    for warning in catalog.warnings:
        print(f"warning: {warning}", file=err)
    discount, _ = viewer.log_settings(catalog.metadata)
    if args.game is None or any(c in args.game for c in "*?["):
        entries = viewer.filter_entries(
            catalog.entries, args.game, args.min_length, args.outcome, args.last
        )
        if args.json:
            print(viewer.dumps([viewer.summary_row(e) for e in entries]), file=out)
        else:
            print(viewer.format_table(entries), file=out)
            print(f"{len(entries)} of {len(catalog.entries)} games", file=err)
        return 0
    entry = catalog.find(args.game)
    record = entry.record
    diagnosis = model = None
    if args.model is not None:
        from muzero.replay.diagnose import diagnose, format_diagnosis, load_model, plot_errors

        network, payload, config = load_model(args.model, record)
        if not catalog.metadata.get("config"):
            discount = config.game.discount  # an old log without its config: trust the model's
        trained = config.training.num_unroll_steps
        depth = args.depth if args.depth is not None else max(trained, 1)
        diagnosis = diagnose(
            network,
            record,
            depth,
            discount,
            two_player=viewer.is_two_player(record),
            trained_depth=trained,
        )
        model = viewer.ModelNumbers(diagnosis.pred_value[:, 0], diagnosis.pred_reward[:, 1])
    view = viewer.GameView.build(record, discount, model=model)
    quiet = bool(args.export or args.json)
    if args.export:
        from muzero.replay import export

        fps = args.play if args.play is not None else 2.0
        if Path(args.export).suffix.lower() == ".gif":
            export.export_gif(view, args.export, fps=fps)
        else:
            export.export_mcap(view, args.export, catalog.metadata)
        print(f"wrote {args.export}", file=err)
    if args.json:
        doc = viewer.game_json(view, entry.path)
        if diagnosis is not None:
            doc["diagnosis"] = diagnosis.to_json()
        print(viewer.dumps(doc), file=out)
    if diagnosis is not None and not args.json:
        title = (
            f"model {payload['path']} (step {payload.get('step', '?')}, trained to unroll "
            f"{trained}) on game {record.game_id} ({record.length} steps)"
        )
        print(format_diagnosis(diagnosis, title), file=out)
        plot = args.plot or f"{record.game_id.replace('/', '_')}-model-error.png"
        try:
            plot_errors(diagnosis, plot, f"{record.game_id}: model error against unroll depth")
        except OSError as e:
            raise _ReplayUsageError(f"{plot}: cannot write the plot: {e.strerror or e}") from None
        print(f"wrote {plot}", file=err)
        if not (args.step or args.play is not None):
            return 0
    if quiet:
        return 0
    if args.play is not None:
        viewer.play(view, out, args.play, clear=out.isatty())
    elif sys.stdin.isatty() and out.isatty():
        viewer.step_through(view, viewer.terminal_keys(), out, clear=True)
    else:  # not a terminal (a pipe, a file): every frame, one after another
        viewer.play(view, out, fps=math.inf)
    return 0


def _add_replay_parser(sub: argparse._SubParsersAction) -> None:
    replay = sub.add_parser(
        "replay",
        help="list, step through, export and diagnose recorded games",
        description="Without --game: a table of the games found. With --game ID: step through "
        "that game (n/p or arrows, q quits; every frame at once when not a terminal).",
    )
    replay.add_argument("path", help="an MCAP file, a run directory or its replay/ folder")
    replay.add_argument(
        "--game",
        metavar="ID",
        help="the game to show ('latest': the newest); an ID with * or ? filters the table",
    )
    replay.add_argument("--min-length", type=int, default=0, metavar="N", help="table filter")
    replay.add_argument(
        "--outcome", metavar="WHAT", help="table filter: win, loss, draw (player 0) or e.g. '>=10'"
    )
    replay.add_argument("--last", type=int, metavar="N", help="only the N most recent games")
    replay.add_argument(
        "--play",
        type=float,
        nargs="?",
        const=2.0,
        metavar="FPS",
        help="run the game at FPS steps a second (default 2) instead of stepping by keys",
    )
    replay.add_argument(
        "--follow", action="store_true", help="print each new game of a running run"
    )
    replay.add_argument("--poll", type=float, default=1.0, metavar="S", help=argparse.SUPPRESS)
    replay.add_argument("--max-games", type=int, metavar="N", help="--follow: stop after N games")
    replay.add_argument("--timeout", type=float, metavar="S", help="--follow: stop after S s")
    replay.add_argument(
        "--export", metavar="FILE", help="write the game to FILE.gif, or FILE.mcap for Foxglove"
    )
    replay.add_argument("--json", action="store_true", help="print JSON instead of text")
    replay.add_argument(
        "--model",
        metavar="CHECKPOINT",
        help="re-run this checkpoint on the game: error of value and reward per unroll depth",
    )
    replay.add_argument(
        "--depth",
        type=int,
        metavar="K",
        help="--model: unroll depth (default: the checkpoint's training unroll; more = beyond)",
    )
    replay.add_argument(
        "--plot", metavar="PNG", help="--model: where the plot goes (default ID-model-error.png)"
    )
    replay.add_argument("--step", action="store_true", help="--model: also step through the game")
    replay.set_defaults(func=_replay)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="muzero", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    train = sub.add_parser("train", help="train an agent from a TOML config")
    train.add_argument("config", nargs="?", help="a config file, e.g. configs/tictactoe.toml")
    train.add_argument(
        "--run-dir",
        type=Path,
        default=None,
        help="where the run lives (default runs/<config name>-<date-time>)",
    )
    train.add_argument(
        "--sync",
        action="store_true",
        help="self-play and training in turns in one process (reproducible)",
    )
    train.add_argument(
        "--resume", metavar="RUN_DIR", default=None, help="continue a stopped or killed run"
    )
    train.add_argument("--seed", type=int, default=None, help="override the config's seed")
    train.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set search.num_simulations=50",
    )
    train.set_defaults(func=_train)

    ev = sub.add_parser(
        "evaluate",
        help="score a checkpoint: both seats against an opponent, or episode returns",
    )
    ev.add_argument("checkpoint", help="a checkpoint file or a run directory (its latest)")
    ev.add_argument(
        "--opponent",
        default="random",
        help="random, perfect (tictactoe), alphabeta:DEPTH (connect_four), mcts:SIMS, "
        "or another checkpoint (default random)",
    )
    ev.add_argument("--games", type=int, default=100, help="games per seat (default 100)")
    ev.add_argument(
        "--episodes", type=int, default=20, help="single-agent games: episodes (default 20)"
    )
    ev.add_argument("--num-simulations", type=int, default=None, help="the agent's search budget")
    ev.add_argument(
        "--opponent-simulations", type=int, default=None, help="an opponent checkpoint's budget"
    )
    ev.add_argument(
        "--raw-policy", action="store_true", help="single-agent games: act on f's policy, no search"
    )
    ev.add_argument(
        "--live-weights",
        action="store_true",
        help="play the weights self-play used, not the run's average (training.ema_decay)",
    )
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    ev.set_defaults(func=_evaluate)

    league = sub.add_parser("league", help="round robin of a run's checkpoints and anchors, rated")
    league.add_argument("run_dir", help="a training run directory")
    league.add_argument(
        "--anchors",
        default="random,mcts:100",
        help="fixed players besides the checkpoints, comma-separated (random is always one)",
    )
    league.add_argument("--games", type=int, default=20, help="games per pair and seat")
    league.add_argument(
        "--max-checkpoints",
        type=int,
        default=8,
        help="evenly spaced checkpoints, last kept; 0: all",
    )
    league.add_argument("--num-simulations", type=int, default=None)
    league.add_argument(
        "--sample-moves",
        type=int,
        default=1,
        help="opening moves each checkpoint samples from its search policy (varies the games)",
    )
    league.add_argument("--seed", type=int, default=0)
    league.add_argument(
        "--plot", default=None, help="PNG path (default RUN_DIR/league/ratings.png)"
    )
    league.add_argument("--json", action="store_true")
    league.set_defaults(func=_league)

    play = sub.add_parser("play", help="play a board game against a checkpoint in the terminal")
    play.add_argument("checkpoint", help="a checkpoint file or a run directory (its latest)")
    play.add_argument("--second", action="store_true", help="let the agent move first")
    play.add_argument("--num-simulations", type=int, default=None)
    play.add_argument("--seed", type=int, default=0)
    play.set_defaults(func=_play)
    _add_replay_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; errors in user input print one line and exit with status 2."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, CheckpointError) as e:
        print(f"muzero: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
