"""Replay memory: resident memory stays flat once the buffer holds `capacity` frames.

Adds synthetic Atari-sized records (one 3x96x96 uint8 frame per step, sequences of 200 steps
with 32 context and 15 lookahead steps, as atari_paper.toml sends them) to a ReplayBuffer with
`--capacity` frames, up to `--fill` times the capacity, sampling a batch after every record as
the learner would. Prints resident set size (RSS, from /proc/self/statm) against frames added;
the last line is one JSON object with RSS at 1x, 2x and the final fill, and the buffer's own
array bytes.

Usage: python scripts/bench_replay_memory.py [--capacity 20000] [--fill 4]
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from muzero.benchmarking import print_result
from muzero.config import ReplayConfig
from muzero.replay.buffer import ReplayBuffer
from muzero.replay.records import GameRecord


def rss_mb() -> float:
    """Resident set size of this process in MiB."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def record(rng: np.random.Generator, length: int, frame: tuple[int, ...]) -> GameRecord:
    """A cut sequence with random frames and search statistics."""
    return GameRecord(
        observations=rng.integers(0, 255, (length, *frame), dtype=np.uint8),
        actions=rng.integers(0, 18, length),
        rewards=rng.random(length, dtype=np.float32),
        to_play=np.zeros(length, np.int8),
        legal_masks=np.ones((length, 18), bool),
        root_values=rng.random(length, dtype=np.float32),
        policy_targets=np.full((length, 18), 1 / 18, np.float32),
        terminated=False,
        context=32,
        lookahead=15,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--capacity", type=int, default=20_000, help="frames")
    parser.add_argument("--fill", type=float, default=4.0, help="frames added / capacity")
    parser.add_argument("--batch", type=int, default=32)
    args = parser.parse_args()
    frame = (3, 96, 96)
    config = ReplayConfig(capacity=args.capacity, td_steps=10, prioritized=True)
    buffer = ReplayBuffer(config, frame, np.uint8, 18, 0.997, False, stack_frames=32)
    rng = np.random.default_rng(0)
    start = rss_mb()
    points = []
    length = 32 + 200 + 15
    while buffer.positions_added < args.fill * args.capacity:
        buffer.add(record(rng, length, frame))
        buffer.sample(args.batch, 5, rng)
        filled = buffer.positions_added / args.capacity
        points.append((filled, rss_mb() - start))
        if len(points) % 20 == 0:
            print(json.dumps({"fill": round(filled, 2), "frames_held": len(buffer),
                              "rss_mb": round(points[-1][1], 1)}))  # fmt: skip

    def at(fill: float) -> float:
        return round(max(r for f, r in points if f <= fill), 1)

    after_full = [r for f, r in points if f >= 1.0]
    print_result(
        {
            "capacity_frames": args.capacity,
            "frame_bytes": int(np.prod(frame)),
            "frames_held": len(buffer),
            "buffer_array_mb": round(buffer.resident_bytes() / 2**20, 1),
            "rss_growth_mb_at_1x": at(1.0),
            "rss_growth_mb_at_2x": at(2.0),
            "rss_growth_mb_final": round(points[-1][1], 1),
            "rss_growth_mb_max_after_full": round(max(after_full), 1),
            "rss_growth_mb_min_after_full": round(min(after_full), 1),
            "fill": args.fill,
        }
    )


if __name__ == "__main__":
    main()
