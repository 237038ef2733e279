"""`muzero convert EPISODES_DIR OUT.mcap --game GAME_ID`: episodes saved as `.npz` files to a
replay store (the format and the rules are in `muzero.replay.convert`).

numpy and the games are imported inside `run`, so that `muzero --help` starts fast.
"""

from __future__ import annotations

import argparse
import sys

HELP = "write a directory of gymnasium-style episodes (.npz) as an MCAP replay store"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `muzero convert` arguments."""
    parser.add_argument("episodes", help="a directory of .npz episode files")
    parser.add_argument("out", help="the store file to write, e.g. data/cartpole.mcap")
    parser.add_argument(
        "--game", required=True, metavar="GAME_ID", help="the game played, e.g. CartPole-v1"
    )


def run(args: argparse.Namespace) -> int:
    """Run `muzero convert`: 0 once written, 2 with one line when nothing could be."""
    from muzero.replay.convert import ConvertError, convert_episodes

    try:
        result = convert_episodes(args.episodes, args.out, args.game, progress=sys.stderr)
    except ConvertError as e:
        print(f"muzero: error: {e}", file=sys.stderr)
        return 2
    skipped = f"; {len(result.skipped)} file(s) skipped" if result.skipped else ""
    mean = result.steps / max(result.episodes, 1)
    print(
        f"wrote {args.out}: {result.episodes} episodes, {result.steps} steps "
        f"({mean:.1f} per episode){skipped}",
        file=sys.stderr,
    )
    return 0
