"""Offline A/B for MinAtar models: train a fresh network on a run's stored replay, probe its Q.

An online 20-minute run is one noisy sample of a change (same-config runs have ended 1.5-2.8
apart in Asterix). This fixes the data instead: it trains a fresh network, with the run's config
and any `--set` changes, on the run's last `--segments` replay files (the learner alone, with
priorities refreshed as in training), and every `--every` steps scores its one-step
Q(s, a) = r + discount * v(g(s, a)) on a fixed set of labelled states:

- `q_auc`: as `probe_fatal_actions.py`, the (fatal, safe) pairs at the choice points (states
  where some actions end the episode at once and some do not) that Q ranks correctly;
- `fatal_auc`: per action, over every labelled state, how often Q(s, a) where a is fatal is below
  Q(s', a) where a is safe, pooled over the actions (ties half): many more fatal examples than
  the choice points hold, so it moves less from one checkpoint to the next;
- `q_fatal`, `q_reward`, `q_neither`: the mean Q of the actions that end the episode, that earn
  a reward at once, and that do neither (a model that learned rewards but not deaths has
  `q_fatal` near `q_neither`; the true one-step value of a fatal move is 0).

The labels come from `label`: episodes played with a checkpoint's policy (sampled from f's
prior), each state's per-action outcomes found by stepping copies of the game
(`probe_fatal_actions.step_outcomes`).

Usage: python scripts/offline_q_probe.py label CHECKPOINT LABELS.npz [--episodes 60]
       python scripts/offline_q_probe.py train RUN_DIR LABELS.npz [--steps 6000] [--every 1000]
           [--segments 8] [--set KEY=VALUE ...]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from benchlib import print_result, read_last_segments
from probe_fatal_actions import ModelScorer, action_aucs, pair_wins, step_outcomes
from q_spread import one_step, step_q

from muzero.networks import MuZeroNetwork
from muzero.runtime import configure_torch


def label_states(checkpoint: str, episodes: int, seed: int) -> dict[str, np.ndarray]:
    """Play `episodes` with the checkpoint's prior; every state's encoded observation
    [N, *obs], fatal mask [N, A] and immediate reward [N, A]."""
    import gymnasium
    import minatar.gym

    minatar.gym.register_envs()
    scorer = ModelScorer(checkpoint)
    game = scorer.game
    if not game.name.startswith("MinAtar/"):
        raise SystemExit(f"{checkpoint}: a {game.name} checkpoint; this probe needs MinAtar")
    env = gymnasium.make(game.name, sticky_action_prob=game.sticky_action_prob)
    rng = np.random.default_rng(seed)
    observations, fatal, reward = [], [], []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        scorer.reset()
        done = False
        while not done:
            reward_now, fatal_now = step_outcomes(env)
            logits, _ = scorer.scores(np.asarray(observation))
            prior = np.exp(logits - logits.max())
            action = int(rng.choice(len(prior), p=prior / prior.sum()))
            scorer.record_action(action)
            observations.append(scorer._encoded.copy())
            fatal.append(fatal_now)
            reward.append(reward_now)
            observation, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    return {
        "observation": np.stack(observations),
        "fatal": np.stack(fatal),
        "reward": np.stack(reward),
        "discount": np.float64(game.discount),
    }


def score_q(q: np.ndarray, fatal: np.ndarray, reward: np.ndarray) -> dict[str, float | None]:
    """The probe's figures for one-step Q [N, A] against the labels fatal [N, A] (bool) and
    reward [N, A]; None where a figure has no examples."""
    choice = fatal.any(1) & ~fatal.all(1)
    pairs = [w for qq, f in zip(q[choice], fatal[choice], strict=True) for w in pair_wins(qq, f)]
    _, fatal_auc = action_aucs(fatal, q)
    paid = (reward > 0) & ~fatal
    neither = ~fatal & ~paid

    def mean(mask: np.ndarray) -> float | None:
        return round(float(q[mask].mean()), 4) if mask.any() else None

    return {
        "q_auc": round(float(np.mean(pairs)), 4) if pairs else None,
        "fatal_auc": None if fatal_auc is None else round(fatal_auc, 4),
        "q_fatal": mean(fatal),
        "q_reward": mean(paid),
        "q_neither": mean(neither),
    }


def probe(network: MuZeroNetwork, labels: dict[str, np.ndarray]) -> dict[str, float | None]:
    """`score_q` of the network's one-step Q on the labelled states (in eval mode); with a
    termination head also `end_auc` (`fatal_auc` of its continuation alone) and its mean
    P(end) after fatal and after safe moves."""
    network.eval()
    _, step = one_step(network, labels["observation"])
    num_actions = network.num_actions
    fatal = labels["fatal"]
    scores = score_q(step_q(step, float(labels["discount"]), num_actions), fatal, labels["reward"])
    if step.continuation is not None:
        keep = step.continuation.view(-1, num_actions).numpy()  # [N, A] 1 - P(end)
        _, end_auc = action_aucs(fatal, keep)
        scores["end_auc"] = None if end_auc is None else round(end_auc, 4)
        scores["p_end_fatal"] = round(float(1 - keep[fatal].mean()), 4) if fatal.any() else None
        scores["p_end_safe"] = round(float(1 - keep[~fatal].mean()), 4)
    return scores


def train(args: argparse.Namespace) -> None:
    """Train a fresh network on the run's stored replay and probe it every `--every` steps."""
    from muzero.config import load_config
    from muzero.environment import build_network
    from muzero.training.learner import Learner, sample_batch
    from muzero.training.run import make_buffer

    config = load_config(f"{args.run_dir}/config.toml", args.set)
    torch.manual_seed(args.seed)
    network, probe_game = build_network(config)
    learner = Learner(network, config.training)
    buffer = make_buffer(config, probe_game)
    records, files = read_last_segments(args.run_dir, args.segments)
    for record in records:
        buffer.add(record)
    labels = dict(np.load(args.labels))
    print(f"{len(buffer)} positions from {files} files; {len(labels['fatal'])} labelled states")
    rng = np.random.default_rng(args.seed)
    history, start = [], time.perf_counter()
    for step in range(1, args.steps + 1):
        batch = sample_batch(buffer, config.training, rng, learner.step)
        losses = learner.train_step(batch)
        if buffer.config.prioritized:
            buffer.update_priorities(batch.index, learner.last_priority)
        if step % args.every == 0 or step == args.steps:
            row = {"step": step, **probe(network, labels), "value_loss": losses["value_loss"]}
            if "termination_loss" in losses:
                row["termination_loss"] = losses["termination_loss"]
            history.append(row)
            print(row, flush=True)
    seconds = time.perf_counter() - start
    print_result(
        {
            "run_dir": args.run_dir,
            "set": args.set,
            "steps_per_s": args.steps / seconds,
            **history[-1],
            "history": history,
        }
    )


def main() -> None:
    """Parse arguments and run `label` or `train`."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    label = sub.add_parser("label", help="play episodes with a checkpoint and label each state")
    label.add_argument("checkpoint")
    label.add_argument("labels", help="the .npz file to write")
    label.add_argument("--episodes", type=int, default=60)
    label.add_argument("--seed", type=int, default=2000)
    fit = sub.add_parser("train", help="train a fresh network on a run's replay and probe it")
    fit.add_argument("run_dir")
    fit.add_argument("labels")
    fit.add_argument("--steps", type=int, default=6000)
    fit.add_argument("--every", type=int, default=1000)
    fit.add_argument("--segments", type=int, default=8)
    fit.add_argument("--seed", type=int, default=0)
    fit.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    configure_torch()
    if args.command == "label":
        labels = label_states(args.checkpoint, args.episodes, args.seed)
        np.savez(args.labels, **labels)
        fatal = labels["fatal"]
        print_result(
            {
                "labels": args.labels,
                "states": len(fatal),
                "choice_points": int((fatal.any(1) & ~fatal.all(1)).sum()),
                "fatal_rate_by_action": [round(float(x), 4) for x in fatal.mean(0)],
            }
        )
    else:
        train(args)


if __name__ == "__main__":
    main()
