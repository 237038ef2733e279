"""Replay store speed: writing and reading MinAtar-sized games, in µs per step, on one core.

Writes `--games` synthetic games of `--length` steps (10x10x10 bool frames, 6 actions, as
MinAtar Seaquest's) with `GameWriter.write_many` in batches of 32, as an actor does, then reads
the segment back with `read_games`, as the learner's tailer does. Each `step_records` view
("none", "light": the default, "full") is timed `--repeats` times; the medians are reported.
`--images off` leaves out the /image channel (on by default for MinAtar's planes).
The last line of output is one JSON object ({view: {"write_us_per_step", "read_us_per_step"}}).

Random frames compress worse than real ones: `--source SEGMENT.mcap` times the games of a
recorded segment instead (the first `--games` of them).

Usage: python scripts/bench_store.py [--games 500] [--length 200] [--repeats 3]
           [--source runs/x/replay/actor0-000001.mcap] [--images auto|on|off]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from muzero.benchmarking import print_result
from muzero.replay.records import GameRecord
from muzero.replay.store import GameWriter, read_games
from muzero.runtime import configure_torch


def minatar_games(num_games: int, length: int, seed: int = 0) -> list[GameRecord]:
    """Random games shaped as MinAtar Seaquest's records: [T, 10, 10, 10] bool frames."""
    rng = np.random.default_rng(seed)
    games = []
    for i in range(num_games):
        policy = rng.random((length, 6)).astype(np.float32)
        games.append(
            GameRecord(
                observations=rng.random((length, 10, 10, 10)) < 0.05,
                actions=rng.integers(0, 6, length).astype(np.int64),
                rewards=(rng.random(length) < 0.03).astype(np.float32),
                to_play=np.zeros(length, np.int8),
                legal_masks=np.ones((length, 6), np.bool_),
                root_values=rng.uniform(0, 5, length).astype(np.float32),
                policy_targets=policy / policy.sum(1, keepdims=True),
                game_id=f"bench-{i}",
                game="MinAtar/Seaquest-v0",
            )
        )
    return games


def time_view(
    games: list[GameRecord], view: str, images: bool | None, directory: Path
) -> tuple[float, float]:
    """CPU seconds to write `games` into one segment with `view` and `images` (None: auto, on
    for MinAtar's planes), and to read that segment back."""
    writer = GameWriter(
        directory,
        view,
        {"bench": "store"},
        games_per_segment=len(games),
        step_records=view,
        images=images,
    )
    start = time.process_time()
    for i in range(0, len(games), 32):
        writer.write_many(games[i : i + 32])
    writer.close()
    write_s = time.process_time() - start
    (path,) = writer.finished_paths
    start = time.process_time()
    result = read_games(path)
    read_s = time.process_time() - start
    if len(result.games) != len(games) or result.problems:
        raise RuntimeError(f"{path}: read back {len(result.games)} games, {result.problems}")
    Path(path).unlink()
    return write_s, read_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", type=int, default=500)
    parser.add_argument("--length", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--source", help="a recorded segment whose games to time instead")
    parser.add_argument(
        "--images", choices=("auto", "on", "off"), default="auto", help="the /image channel"
    )
    args = parser.parse_args()
    configure_torch()
    if args.source:
        games = read_games(args.source).games[: args.games]
        if not games:
            raise SystemExit(f"{args.source}: no complete games to time")
    else:
        games = minatar_games(args.games, args.length)
    steps = sum(len(g.actions) for g in games)
    images = {"auto": None, "on": True, "off": False}[args.images]
    result = {}
    with tempfile.TemporaryDirectory() as tmp:
        for view in ("none", "light", "full"):
            times = [time_view(games, view, images, Path(tmp)) for _ in range(args.repeats)]
            write_us = statistics.median(w for w, _ in times) / steps * 1e6
            read_us = statistics.median(r for _, r in times) / steps * 1e6
            result[view] = {"write_us_per_step": write_us, "read_us_per_step": read_us}
            print(
                f"step_records={view}, images {args.images}: write {write_us:.2f} µs/step, "
                f"read {read_us:.2f} µs/step "
                f"({len(games)} games, {steps} steps, median of {args.repeats}, CPU time)"
            )
    print_result(result)


if __name__ == "__main__":
    main()
