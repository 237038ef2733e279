"""The `muzero` command line: train, evaluate, league, play, replay, convert and diagnose.

Each command lives in its layer as a pair: a function that adds its arguments to a parser and one
that runs it. The command modules import torch and the games only inside their run functions, so
that `muzero --help` starts fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NamedTuple

from muzero.config import ConfigError
from muzero.diagnostics import command as diagnose
from muzero.evaluation import command as evaluation
from muzero.replay import command as convert
from muzero.replay.logs import command as replay
from muzero.training import command as train


class _Command(NamedTuple):
    """A subcommand: its name, one line of help, and the pair of functions in its layer."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None  # the subcommand's --help text; `help` when None


_COMMANDS = (
    _Command("train", "train an agent from a TOML config", train.add_arguments, train.run),
    _Command(
        "evaluate",
        "score a checkpoint: both seats against an opponent, or episode returns",
        evaluation.add_evaluate_arguments,
        evaluation.run_evaluate,
    ),
    _Command(
        "league",
        "round robin of a run's checkpoints and anchors, rated",
        evaluation.add_league_arguments,
        evaluation.run_league,
    ),
    _Command(
        "play",
        "play a board game against a checkpoint in the terminal",
        evaluation.add_play_arguments,
        evaluation.run_play,
    ),
    _Command(
        "replay", replay.HELP, replay.add_arguments, replay.run, description=replay.DESCRIPTION
    ),
    _Command("convert", convert.HELP, convert.add_arguments, convert.run),
    _Command(
        "diagnose",
        "model probes over a run: value bias, Q spread, and whether the model sees which moves "
        "end the episode",
        diagnose.add_arguments,
        diagnose.run,
    ),
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="muzero", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for command in _COMMANDS:
        subparser = sub.add_parser(
            command.name, help=command.help, description=command.description or command.help
        )
        command.add_arguments(subparser)
        subparser.set_defaults(func=command.run)
    return parser


def _user_errors() -> tuple[type[Exception], ...]:
    """The errors in user input that end the command with one line instead of a traceback."""
    errors: list[type[Exception]] = [ConfigError]
    # Looked up, not imported: importing muzero.checkpoint imports torch, and an error of a
    # module that was never imported cannot have been raised.
    checkpoint = sys.modules.get("muzero.checkpoint")
    if checkpoint is not None:
        errors.append(checkpoint.CheckpointError)
    return tuple(errors)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; errors in user input print one line and exit with status 2."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except Exception as e:
        if not isinstance(e, _user_errors()):
            raise
        print(f"muzero: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
