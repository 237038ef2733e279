"""How far apart are the model's one-step Q-values across the actions of the positions it played?

For positions drawn uniformly from stored records, the one-step Q(s, a) of every legal action
(`one_step`) gives per position the spread max - min and the standard deviation over the legal
actions (reported as percentiles over the positions), beside the entropy of f's policy and of
the stored policy targets and how often each one's most likely action is the best by Q.

Why it matters: the Gumbel policy target softmax(log pi + sigma(completedQ)) rescales Q to [0, 1]
across the root's actions, so whatever spreads the Q-values apart, real or not, becomes up to
(c_visit + max N) c_scale logits between actions. g is trained only on the actions that were
played; a wide spread where most moves are equivalent means g is guessing.
"""

from __future__ import annotations

import numpy as np

from muzero.networks.stacking import stack_from_flat
from muzero.replay.records import GameRecord
from muzero.replay.store.foxglove import policy_entropy
from muzero.search.tree import masked_log_softmax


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
    out: dict[str, float] = {"positions": int(q.shape[0])}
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
    records: list[GameRecord], positions: int, rng: np.random.Generator, stack: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(network inputs [N, *input], policy targets [N, A], legal masks [N, A]) of N distinct
    positions drawn uniformly over all the records' steps; with `stack` > 1 each input is the
    last `stack` frames and actions of its record (`game.stack_frames`)."""
    lengths = np.array([r.length for r in records], np.int64)
    total = int(lengths.sum())
    if total == 0:
        raise ValueError("the records hold no positions")
    ends = np.cumsum(lengths)
    flat = np.sort(rng.choice(total, size=min(positions, total), replace=False))
    which = np.searchsorted(ends, flat, side="right")
    step = flat - (ends - lengths)[which]
    inputs, targets, legal = [], [], []
    for g in np.unique(which):
        record, t = records[g], step[which == g]
        if stack > 1:
            inputs.append(stack_from_flat(record.observations, record.actions, t, t, stack))
        else:
            inputs.append(record.observations[t])
        targets.append(record.policy_targets[t])
        legal.append(record.legal_masks[t])
    return np.concatenate(inputs), np.concatenate(targets), np.concatenate(legal)


def format_q_spread(stats: dict) -> list[str]:
    """The report's lines of text."""
    lines = [
        f"Q spread: positions {stats['positions']}; max - min over the legal actions "
        f"p10/p50/p90 {stats['spread_p10']:.3f} / {stats['spread_p50']:.3f} / "
        f"{stats['spread_p90']:.3f}",
        f"  entropy of f's policy {stats['prior_entropy']:.3f}, of the targets "
        f"{stats['target_entropy']:.3f} (uniform {stats['max_entropy']:.3f})",
        f"  most likely action is the best by Q: f's policy {stats['prior_argmax_is_best_q']:.2f}"
        f", the targets {stats['target_argmax_is_best_q']:.2f} of the positions",
    ]
    for a, (mean, share) in enumerate(
        zip(stats["q_mean_by_action"], stats["target_share_by_action"], strict=True)
    ):
        shown = "-" if mean is None else f"{mean:.3f}"
        lines.append(f"  action {a}: mean Q {shown}, share of the targets {share:.3f}")
    return lines
