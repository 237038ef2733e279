"""ALE Atari throughput: self-play frames per second and learner samples per second.

For `configs/atari_small.toml` and `configs/atari_paper.toml` (the paper's network, with fewer
simulations and a smaller batch allowed on a CPU), on the CPU and on CUDA when present:

- self-play: one actor (B games in lockstep, batched search, frame stacks) plays `--moves`
  lockstep moves after a warm-up; frames/s counts emulator frames (agent steps x frame_skip).
- learner: the actor's records fill a replay buffer; `--steps` training steps are timed;
  samples/s = batch size x steps/s (frame stacks assembled at sample time included).

Then a short end-to-end run (`muzero train configs/atari_small.toml --sync` on Breakout for
`--e2e-seconds`) checks that the pipeline writes replay segments and checkpoints.

Usage: python scripts/bench_atari_throughput.py [--moves 20] [--steps 5] [--paper-simulations 8]
           [--paper-batch 32] [--e2e-seconds 90]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time

import numpy as np
import torch

from muzero.benchmarking import print_result, train_for
from muzero.config import load_config
from muzero.environment import build_network, make_game
from muzero.networks.inference import NetworkSearch
from muzero.replay.store import load_directory
from muzero.runtime import configure_torch
from muzero.training.learner import Learner, sample_batch
from muzero.training.selfplay import SelfPlayActor
from muzero.training.trainer import make_buffer


def measure(config, device: str, moves: int, steps: int) -> dict:
    """Self-play frames/s and learner samples/s of one config on one device."""
    torch.manual_seed(config.seed)
    network, probe = build_network(config)
    network.to(device)
    game = make_game(config, config.selfplay.games_per_actor, seed=config.seed)
    search = NetworkSearch(network, config.search, config.game.discount, False, device)
    actor = SelfPlayActor(game, search, config, np.random.default_rng(0))
    records = []
    for _ in range(2):  # warm-up: kernels, allocations
        records += actor.play_move()
    start = time.perf_counter()
    for _ in range(moves):
        records += actor.play_move()
    selfplay_seconds = time.perf_counter() - start
    agent_steps = moves * game.num_envs
    # Cut what the actor holds into records so the learner has data.
    for b in range(game.num_envs):
        if actor._move[b] > actor._window_context[b]:
            records.append(actor._record(b, terminated=False, lookahead=0))
    buffer = make_buffer(config, probe)
    for record in records:
        buffer.add(record)
    learner = Learner(network, config.training, device)
    rng = np.random.default_rng(0)
    t = config.training
    learner.train_step(sample_batch(buffer, t, rng))  # warm-up
    start = time.perf_counter()
    for _ in range(steps):
        learner.train_step(sample_batch(buffer, t, rng))
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    learn_seconds = time.perf_counter() - start
    return {
        "device": device,
        "games": game.num_envs,
        "simulations": config.search.num_simulations,
        "batch_size": t.batch_size,
        "selfplay_agent_steps_per_s": round(agent_steps / selfplay_seconds, 2),
        "selfplay_frames_per_s": round(agent_steps * config.game.frame_skip / selfplay_seconds, 1),
        "learner_samples_per_s": round(t.batch_size * steps / learn_seconds, 2),
        "learner_steps_per_s": round(steps / learn_seconds, 3),
        "parameters": sum(p.numel() for p in network.parameters()),
    }


def end_to_end(seconds: float) -> dict:
    """A short sync run of atari_small on Breakout: did it write replay and checkpoints?"""
    overrides = [
        "training.min_replay_positions=200", "training.checkpoint_interval=20",
        "selfplay.games_per_actor=4", "selfplay.sequence_length=50", "training.train_ratio=0.1",
        "evaluation.games=0",
    ]  # fmt: skip
    run_dir, _, _ = train_for("configs/atari_small.toml", seconds, None, True, overrides)
    records, warnings = load_directory(run_dir / "replay")
    metrics = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines()]
    steps = max((m["step"] for m in metrics), default=0)
    return {
        "e2e_records": len(records),
        "e2e_store_warnings": len(warnings),
        "e2e_training_steps": steps,
        "e2e_checkpoints": len(list((run_dir / "checkpoints").glob("checkpoint-*.pt"))),
        "e2e_run_dir": str(run_dir),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moves", type=int, default=20, help="timed lockstep moves")
    parser.add_argument("--steps", type=int, default=5, help="timed training steps")
    parser.add_argument("--paper-simulations", type=int, default=8)
    parser.add_argument("--paper-batch", type=int, default=32)
    parser.add_argument("--paper-games", type=int, default=8)
    parser.add_argument("--e2e-seconds", type=float, default=90.0)
    args = parser.parse_args()
    configure_torch()
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    small = load_config("configs/atari_small.toml")
    paper = load_config(
        "configs/atari_paper.toml",
        [
            f"search.num_simulations={args.paper_simulations}",
            f"training.batch_size={args.paper_batch}",
            f"selfplay.games_per_actor={args.paper_games}",
        ],
    )
    result: dict = {}
    for name, config in (("small", small), ("paper", paper)):
        for device in devices:
            row = measure(config, device, args.moves, args.steps)
            print(json.dumps({"config": name, **row}), file=sys.stderr)
            for key, value in row.items():
                result[f"{name}_{device}_{key}"] = value
    result["max_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    if args.e2e_seconds > 0:
        result.update(end_to_end(args.e2e_seconds))
    print_result(result)


if __name__ == "__main__":
    main()
