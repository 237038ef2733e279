"""`muzero replay`: list a log's games, step through one, export it, diagnose a model on it.

The log tools (numpy, mcap, the games) are imported inside `run`, so `muzero --help` starts fast.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

HELP = "list, step through, export and diagnose recorded games"
DESCRIPTION = (
    "Without --game: a table of the games found. With --game ID: step through "
    "that game (n/p or arrows, q quits; every frame at once when not a terminal)."
)


class ReplayUsageError(ValueError):
    """A `muzero replay` option that cannot be used as given."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of `muzero replay` to ``parser``."""
    parser.add_argument("path", help="an MCAP file, a run directory or its replay/ folder")
    parser.add_argument(
        "--game",
        metavar="ID",
        help="the game to show ('latest': the newest); an ID with * or ? filters the table",
    )
    parser.add_argument("--min-length", type=int, default=0, metavar="N", help="table filter")
    parser.add_argument(
        "--outcome", metavar="WHAT", help="table filter: win, loss, draw (player 0) or e.g. '>=10'"
    )
    parser.add_argument("--last", type=int, metavar="N", help="only the N most recent games")
    parser.add_argument(
        "--play",
        type=float,
        nargs="?",
        const=2.0,
        metavar="FPS",
        help="run the game at FPS steps a second (default 2) instead of stepping by keys",
    )
    parser.add_argument(
        "--follow", action="store_true", help="print each new game of a running run"
    )
    parser.add_argument("--poll", type=float, default=1.0, metavar="S", help=argparse.SUPPRESS)
    parser.add_argument("--max-games", type=int, metavar="N", help="--follow: stop after N games")
    parser.add_argument("--timeout", type=float, metavar="S", help="--follow: stop after S s")
    parser.add_argument(
        "--export", metavar="FILE", help="write the game to FILE.gif, or FILE.mcap for Foxglove"
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.add_argument(
        "--model",
        metavar="CHECKPOINT",
        help="re-run this checkpoint on the game: error of value and reward per unroll depth",
    )
    parser.add_argument(
        "--depth",
        type=int,
        metavar="K",
        help="--model: unroll depth (default: the checkpoint's training unroll; more = beyond)",
    )
    parser.add_argument(
        "--plot", metavar="PNG", help="--model: where the plot goes (default ID-model-error.png)"
    )
    parser.add_argument("--step", action="store_true", help="--model: also step through the game")


def run(args: argparse.Namespace) -> int:
    """Run `muzero replay` with parsed ``args``; the exit status.

    A path that holds no readable log or an option that cannot be used prints one line and gives
    2; a ``--model`` checkpoint that does not fit the game raises CheckpointError, which the
    command line's ``main`` reports the same way.
    """
    from muzero.replay.store import StoreError

    try:
        return _run(args)
    except (StoreError, ReplayUsageError) as e:
        print(f"muzero: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader (e.g. `| head`) has gone: stop quietly, without a second error at exit.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _check(args: argparse.Namespace) -> None:
    from muzero.replay.logs import listing

    if args.outcome is not None:
        try:
            listing.parse_outcome(args.outcome)
        except ValueError as e:
            raise ReplayUsageError(str(e)) from None
    if args.depth is not None and args.depth < 1:
        raise ReplayUsageError(f"--depth {args.depth}: unroll at least 1 step")
    if args.export and Path(args.export).suffix.lower() not in (".gif", ".mcap"):
        raise ReplayUsageError(f"--export {args.export}: the file must end in .gif or .mcap")


def _follow(args: argparse.Namespace) -> int:
    from muzero.replay.logs import frames, stepping
    from muzero.replay.logs.catalog import Entry
    from muzero.replay.logs.follow import follow

    out = sys.stdout
    on_game = None
    if args.play is not None:

        def on_game(entry: Entry) -> None:
            stepping.play(frames.GameView.build(entry.record), out, args.play)

    follow(
        args.path,
        out,
        sys.stderr,
        poll_seconds=args.poll,
        max_games=args.max_games,
        timeout=args.timeout,
        show_existing=args.last or 0,
        on_game=on_game,
    )
    return 0


def _run(args: argparse.Namespace) -> int:
    from muzero.replay.logs import catalog, frames, listing, stepping

    out, err = sys.stdout, sys.stderr
    _check(args)
    if args.follow:
        return _follow(args)
    logs = catalog.open_logs(args.path)
    for warning in logs.warnings:
        print(f"warning: {warning}", file=err)
    discount, _ = catalog.log_settings(logs.metadata)
    if args.game is None or any(c in args.game for c in "*?["):
        entries = listing.filter_entries(
            logs.entries, args.game, args.min_length, args.outcome, args.last
        )
        if args.json:
            print(listing.dumps([listing.summary_row(e) for e in entries]), file=out)
        else:
            print(listing.format_table(entries), file=out)
            print(f"{len(entries)} of {len(logs.entries)} games", file=err)
        return 0
    entry = logs.find(args.game)
    record = entry.record
    diagnosis = model = None
    if args.model is not None:
        # torch is imported only when a model is asked for.
        from muzero.replay.logs.diagnose import diagnose, format_diagnosis, load_model, plot_errors

        network, payload, config = load_model(args.model, record)
        if not logs.metadata.get("config"):
            discount = config.game.discount  # a log without its config: trust the model's
        trained = config.training.num_unroll_steps
        depth = args.depth if args.depth is not None else max(trained, 1)
        diagnosis = diagnose(
            network,
            record,
            depth,
            discount,
            two_player=listing.is_two_player(record),
            trained_depth=trained,
        )
        model = frames.ModelNumbers(diagnosis.pred_value[:, 0], diagnosis.pred_reward[:, 1])
    view = frames.GameView.build(record, discount, model=model)
    quiet = bool(args.export or args.json)
    if args.export:
        from muzero.replay.logs import export  # PIL only when exporting

        fps = args.play if args.play is not None else 2.0
        if Path(args.export).suffix.lower() == ".gif":
            export.export_gif(view, args.export, fps=fps)
        else:
            export.export_mcap(view, args.export, logs.metadata)
        print(f"wrote {args.export}", file=err)
    if args.json:
        doc = frames.game_json(view, entry.path)
        if diagnosis is not None:
            doc["diagnosis"] = diagnosis.to_json()
        print(listing.dumps(doc), file=out)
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
            raise ReplayUsageError(f"{plot}: cannot write the plot: {e.strerror or e}") from None
        print(f"wrote {plot}", file=err)
        if not (args.step or args.play is not None):
            return 0
    if quiet:
        return 0
    if args.play is not None:
        stepping.play(view, out, args.play, clear=out.isatty())
    elif sys.stdin.isatty() and out.isatty():
        stepping.step_through(view, stepping.terminal_keys(), out, clear=True)
    else:  # not a terminal (a pipe, a file): every frame, one after another
        stepping.play(view, out, fps=math.inf)
    return 0
