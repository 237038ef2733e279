"""How far apart are the model's one-step Q-values across actions on the positions self-play stored?

For positions drawn uniformly from a run's last replay segment files, it computes the one-step
Q(s, a) = r(g(h(s), a)) + gamma v(g(h(s), a)) of every legal action with the run's latest
checkpoint, and reports how much Q varies across the actions of a position (the spread max - min
and the standard deviation, as percentiles over positions), f's policy entropy, the stored policy
targets' entropy, and how often each one's most likely action is the best by Q.

Why it matters: the Gumbel policy target softmax(log pi + sigma(completedQ)) rescales Q to [0, 1]
across the root's actions, so whatever spreads the Q-values apart, real or not, becomes up to
(c_visit + max N) c_scale logits between actions. g is only trained on the actions that were
played; a wide spread on positions where most moves are equivalent means g is guessing.

Usage: python scripts/q_spread.py RUN_DIR [--segments 1] [--positions 4000] [--seed 0]
Games whose network input stacks several frames (`game.stack_frames` > 1) are not supported.
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import os

import numpy as np
import torch
from benchlib import print_result, read_last_segments

import muzero
from muzero.checkpoint import CheckpointError
from muzero.networks import MuZeroNetwork
from muzero.networks.network import NetworkOutput
from muzero.replay.foxglove import policy_entropy
from muzero.replay.records import GameRecord
from muzero.runtime import configure_torch
from muzero.search.tree import masked_log_softmax


def one_step(
    network: MuZeroNetwork, observation: np.ndarray
) -> tuple[NetworkOutput, NetworkOutput]:
    """h+f on observations [N, *obs_shape] (outputs [N]), then g+f for every action from each
    (outputs [N * A], state-major: row i * A + a is action a from state i)."""
    num_actions = network.num_actions
    with torch.inference_mode():
        root = network.initial_inference(torch.as_tensor(observation))
        n = observation.shape[0]
        hidden = root.hidden.repeat_interleave(num_actions, dim=0)  # [N * A, *latent]
        step = network.recurrent_inference(hidden, torch.arange(num_actions).repeat(n))
    return root, step


def step_q(step: NetworkOutput, discount: float, num_actions: int) -> np.ndarray:
    """One-step Q [N, A] = r + discount * c * v(g(s, a)) from `one_step`'s outputs [N * A], c the
    termination head's continuation (1 without), as the search backs values up."""
    value = step.value if step.continuation is None else step.continuation * step.value
    return (step.reward + discount * value).view(-1, num_actions).numpy()


def one_step_q(
    network: MuZeroNetwork, observation: np.ndarray, discount: float
) -> tuple[np.ndarray, np.ndarray]:
    """(f's policy logits [N, A], one-step Q [N, A]) of observations [N, *obs_shape]."""
    root, step = one_step(network, observation)
    return root.policy_logits.numpy(), step_q(step, discount, network.num_actions)


def q_spread(
    q: np.ndarray, logits: np.ndarray, target: np.ndarray, legal: np.ndarray
) -> dict[str, float]:
    """Spread of Q [N, A] over the legal actions `legal` [N, A] of each position, with the
    entropies of f's policy (`logits` [N, A]) and the stored targets [N, A] and how often their
    most likely action has the highest Q. Positions need at least one legal action."""
    if not legal.any(1).all():
        raise ValueError("every position needs at least one legal action")
    low = np.where(legal, q, np.inf).min(1)
    high = np.where(legal, q, -np.inf).max(1)
    spread = high - low
    count = legal.sum(1)
    mean = np.where(legal, q, 0.0).sum(1) / count
    std = np.sqrt(np.where(legal, (q - mean[:, None]) ** 2, 0.0).sum(1) / count)
    prior = np.exp(masked_log_softmax(logits, legal))
    best = np.where(legal, q, -np.inf).argmax(1)
    out = {"positions": int(q.shape[0])}
    for p in (10, 50, 90):
        out[f"spread_p{p}"] = float(np.percentile(spread, p))
        out[f"std_p{p}"] = float(np.percentile(std, p))
    out["prior_entropy"] = float(policy_entropy(prior).mean())
    out["target_entropy"] = float(policy_entropy(target).mean())
    out["max_entropy"] = float(np.log(count).mean())
    out["prior_argmax_is_best_q"] = float((prior.argmax(1) == best).mean())
    out["target_argmax_is_best_q"] = float((target.argmax(1) == best).mean())
    return out


def per_action(q: np.ndarray, target: np.ndarray, legal: np.ndarray) -> dict[str, list]:
    """Each action's mean one-step Q [A] over the positions where it is legal (None where it
    never is), and its mean share [A] of the stored policy targets.

    An action the targets have starved (share near 0) whose mean Q sits far from the others' is
    one g hardly sees played: its Q comes from whatever else trains g on that action (with
    `replay.absorbing_targets = "all"`, the random actions past episode ends: value 0)."""
    count = legal.sum(0)
    q_mean = np.where(legal, q, 0.0).sum(0) / np.maximum(count, 1)
    return {
        "q_mean_by_action": [float(x) if n else None for x, n in zip(q_mean, count, strict=True)],
        "target_share_by_action": [float(x) for x in target.mean(0)],
    }


def sample_positions(
    records: list[GameRecord], positions: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(observations [N, *obs], policy targets [N, A], legal masks [N, A]) of N positions drawn
    uniformly over all the records' steps."""
    lengths = np.array([r.length for r in records])
    if lengths.sum() == 0:
        raise ValueError("the records hold no positions")
    ends = np.cumsum(lengths)
    flat = rng.choice(ends[-1], size=min(positions, ends[-1]), replace=False)
    which = np.searchsorted(ends, flat, side="right")
    step = flat - (ends - lengths)[which]
    pick = list(zip(which, step, strict=True))
    return (
        np.stack([records[g].observations[t] for g, t in pick]),
        np.stack([records[g].policy_targets[t] for g, t in pick]),
        np.stack([records[g].legal_masks[t] for g, t in pick]),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--segments", type=int, default=1, help="the last N segment files")
    parser.add_argument("--positions", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    configure_torch()
    try:
        agent = muzero.load_agent(os.path.join(args.run_dir, "checkpoints"))
    except CheckpointError as error:
        raise SystemExit(str(error)) from None
    if agent.config.game.stack_frames > 1:
        raise SystemExit(
            f"{args.run_dir}: game.stack_frames = {agent.config.game.stack_frames}; this probe "
            "reads single stored frames"
        )
    records, num_files = read_last_segments(args.run_dir, args.segments)
    rng = np.random.default_rng(args.seed)
    observation, target, legal = sample_positions(records, args.positions, rng)
    logits, q = one_step_q(agent.network, observation, agent.config.game.discount)
    stats = {**q_spread(q, logits, target, legal), **per_action(q, target, legal)}
    print(
        f"checkpoint step {agent.step}, {stats['positions']} positions: Q spread (max - min) "
        f"p10/p50/p90 {stats['spread_p10']:.3f} / {stats['spread_p50']:.3f} / "
        f"{stats['spread_p90']:.3f}; entropy of f's policy {stats['prior_entropy']:.3f}, of the "
        f"targets {stats['target_entropy']:.3f} (uniform {stats['max_entropy']:.3f})"
    )
    for a, (mean, share) in enumerate(
        zip(stats["q_mean_by_action"], stats["target_share_by_action"], strict=True)
    ):
        shown = "-" if mean is None else f"{mean:.3f}"
        print(f"  action {a}: mean Q {shown}, share of the targets {share:.3f}")
    print_result({"run_dir": args.run_dir, "step": agent.step, "segments": num_files, **stats})


if __name__ == "__main__":
    main()
