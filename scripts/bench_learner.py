"""Learner throughput on one core: steps/s, samples/s and the arithmetic of one training step
against the rate a plain matmul reaches on the same core in the same run.

Usage: python scripts/bench_learner.py [--configs configs/tictactoe.toml ...] [--seconds 5]
    [--steps N] [--repeats 3] [--set KEY=VALUE ...]
Without --configs it measures every network the shipped configs train: tic-tac-toe, connect four,
CartPole, a MinAtar game and atari_small. A step's FLOPs are counted by
`torch.utils.flop_counter` over its forward and backward pass (matmuls and convolutions); its
`matmul_share` is the step's FLOP rate over the measured [1024, 256] x [256, 256] float32 matmul
rate. The last line of output is one JSON object: the machine, the matmul rate and one row per
config.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from muzero.benchmarking import print_result, rate_per_second
from muzero.config import RunConfig, load_config
from muzero.environment import build_network, make_game
from muzero.replay.records import GameRecord
from muzero.runtime import configure_torch
from muzero.training.learner import Learner, sample_batch, unrolled_loss
from muzero.training.trainer import make_buffer

DEFAULT_CONFIGS = [
    "configs/tictactoe.toml",
    "configs/connect_four.toml",
    "configs/cartpole.toml",
    "configs/minatar_breakout.toml",
    "configs/atari_small.toml",
]


def random_games(
    config: RunConfig, num_games: int, seed: int, max_steps: int = 400
) -> list[GameRecord]:
    """Uniformly random games of the configured game, with uniform policy targets, cut at
    `max_steps`: realistic shapes for the learner. Records hold frames, as the actors' do."""
    rng = np.random.default_rng(seed)
    game = make_game(config, num_games, seed)
    steps = []
    alive = np.ones(num_games, bool)
    while alive.any() and len(steps) < max_steps:
        frame, legal, to_play = game.frame(), game.legal_mask(), game.to_play()
        action = (rng.random(legal.shape) * legal).argmax(1)
        reward, done = game.step(action)
        steps.append((frame, action, reward, to_play, legal, alive.copy(), done.copy()))
        alive &= ~done
    records = []
    for b in range(num_games):
        rows = [s for s in steps if s[5][b]]
        legal = np.stack([s[4][b] for s in rows])
        records.append(
            GameRecord(
                observations=np.stack([s[0][b] for s in rows]),
                actions=np.array([s[1][b] for s in rows], np.int64),
                rewards=np.array([s[2][b] for s in rows], np.float32),
                to_play=np.array([s[3][b] for s in rows], np.int8),
                legal_masks=legal,
                root_values=np.zeros(len(rows), np.float32),
                policy_targets=(legal / legal.sum(1, keepdims=True)).astype(np.float32),
                game=config.game.name,
                terminated=bool(rows[-1][6][b]),
            )
        )
    return records


def matmul_gflops(repeats: int = 5, seconds: float = 0.3) -> float:
    """The median float32 rate of a [1024, 256] x [256, 256] matmul on this thread, GFLOP/s."""
    a, b = torch.randn(1024, 256), torch.randn(256, 256)
    flops = 2 * 1024 * 256 * 256
    for _ in range(20):
        a @ b
    rates = []
    for _ in range(repeats):
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            for _ in range(10):
                a @ b
            n += 10
        rates.append(n * flops / (time.perf_counter() - start) / 1e9)
    return statistics.median(rates)


def step_flops(learner: Learner, batch) -> int:
    """FLOPs of one training step's loss, forward and backward (the optimizer's are few)."""
    learner.network.train()
    with FlopCounterMode(display=False) as counter:
        loss = unrolled_loss(learner.network, batch, learner.config)
        loss.total.backward()
    learner.network.zero_grad(set_to_none=True)
    return counter.get_total_flops()


def measure(path: str, overrides: list[str], seconds: float, steps: int, repeats: int) -> dict:
    """Steps/s (median of `repeats` runs of `steps` steps, or of about `seconds` where `steps`
    is 0) and the FLOPs of one step."""
    config = load_config(path, overrides)
    board = config.game.name in ("tictactoe", "connect_four")
    network, probe = build_network(config)
    learner = Learner(network, config.training)
    buffer = make_buffer(config, probe)
    for record in random_games(config, 300 if board else 8, seed=0):
        buffer.add(record)
    rng = np.random.default_rng(0)
    t = config.training
    flops = step_flops(learner, sample_batch(buffer, t, rng))
    for _ in range(3):  # warm-up
        learner.train_step(sample_batch(buffer, t, rng))

    def step() -> int:
        learner.train_step(sample_batch(buffer, t, rng))
        return 1

    steps_per_s = rate_per_second(step, seconds, repeats, steps)
    return {
        "config": config.name,
        "parameters": sum(p.numel() for p in network.parameters()),
        "batch_size": t.batch_size,
        "num_unroll_steps": t.num_unroll_steps,
        "steps_per_s": round(steps_per_s, 2),
        "samples_per_s": round(steps_per_s * t.batch_size, 1),
        "gflop_per_step": round(flops / 1e9, 4),
        "gflops": round(flops * steps_per_s / 1e9, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", "--config", nargs="+", default=DEFAULT_CONFIGS)
    parser.add_argument("--seconds", type=float, default=5.0, help="per timed run")
    parser.add_argument("--steps", type=int, default=0, help="per timed run instead of seconds")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    configure_torch()
    rows = []
    for path in args.configs:
        rate = matmul_gflops()  # beside each config, as the machine's speed drifts
        row = measure(path, args.set, args.seconds, args.steps, args.repeats)
        row["matmul_gflops"] = round(rate, 1)
        row["matmul_share"] = round(row["gflops"] / rate, 3)
        rows.append(row)
        print(
            f"{row['config']}: batch {row['batch_size']}, K={row['num_unroll_steps']}, "
            f"{row['parameters']} parameters: {row['steps_per_s']:.1f} steps/s, "
            f"{row['gflop_per_step']:.3f} GFLOP/step = {row['gflops']:.1f} GFLOP/s, "
            f"{row['matmul_share']:.0%} of the matmul rate ({rate:.0f} GFLOP/s)",
            flush=True,
        )
    print_result({"rows": rows})


if __name__ == "__main__":
    main()
