"""Model diagnosis: re-run a network along a recorded game and measure how its errors compound.

From every start position t the model reads o_t once (k = 0: v^0 = f(h(o_t))) and then unrolls
its dynamics with the recorded actions: s^k = g(s^{k-1}, a_{t+k-1}), r^k its reward and
v^k = f(s^k) its value. The targets are aligned exactly as the learner's (`learner.unrolled_loss`
with `buffer.ReplayBuffer.sample`):

- v^k predicts the value of position t+k from the side to move there: compared with the search
  value nu_{t+k} recorded at that position and with the return z_{t+k} (`targets.n_step_values`,
  ``td_steps`` 0 = Monte Carlo: the return that actually followed). At t+k = T, the absorbing
  state after the last move of a terminated game, the return target is 0 (as in training) and
  there is no search value; a cut game has no value target there.
- r^k predicts u_{t+k} = rewards[t+k-1], the mover's reward for action a_{t+k-1}.

Past the end of the game there are no recorded actions, so (t, k) with t+k > T is NaN. Depths
beyond the unroll the network was trained with show how far its planning horizon can be trusted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from muzero.checkpoint import CheckpointError, load_checkpoint
from muzero.networks import MuZeroNetwork
from muzero.replay.records import GameRecord
from muzero.replay.targets import n_step_values, ply_discount


@dataclass
class Diagnosis:
    """Predictions and targets over start positions t and unroll depths k; NaN where none."""

    pred_value: np.ndarray  # [T, K+1] v^k from start t
    pred_reward: np.ndarray  # [T, K+1] r^k from start t (column 0: NaN, no reward at k = 0)
    search_value: np.ndarray  # [T, K+1] nu_{t+k}
    return_value: np.ndarray  # [T, K+1] z_{t+k}
    target_reward: np.ndarray  # [T, K+1] u_{t+k} = rewards[t+k-1]
    trained_depth: int | None = None  # K the network was trained with, when known

    @property
    def depth(self) -> int:
        """The deepest unroll K measured."""
        return self.pred_value.shape[1] - 1

    @property
    def value_error_search(self) -> np.ndarray:
        """[T, K+1] v^k - nu_{t+k}."""
        return self.pred_value - self.search_value

    @property
    def value_error_return(self) -> np.ndarray:
        """[T, K+1] v^k - z_{t+k}."""
        return self.pred_value - self.return_value

    @property
    def reward_error(self) -> np.ndarray:
        """[T, K+1] r^k - u_{t+k}."""
        return self.pred_reward - self.target_reward

    def by_depth(self) -> dict[str, np.ndarray]:
        """Mean absolute errors [K+1] over the start positions that have a target, and counts."""

        def mean_abs(error: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            valid = np.isfinite(error)
            count = valid.sum(axis=0)
            total = np.where(valid, np.abs(error), 0.0).sum(axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                return np.where(count > 0, total / np.maximum(count, 1), np.nan), count

        vs, n_vs = mean_abs(self.value_error_search)
        vr, n_vr = mean_abs(self.value_error_return)
        rw, n_rw = mean_abs(self.reward_error)
        return {
            "value_vs_search": vs,
            "value_vs_return": vr,
            "reward": rw,
            "count_search": n_vs,
            "count_return": n_vr,
            "count_reward": n_rw,
        }

    def to_json(self) -> dict[str, Any]:
        """Plain lists (NaN as None) of every array and the per-depth summary."""

        def clean(a: np.ndarray) -> Any:
            return [
                [float(x) if math.isfinite(x) else None for x in row]
                for row in np.atleast_2d(a).tolist()
            ]

        summary = self.by_depth()
        return {
            "depth": self.depth,
            "trained_depth": self.trained_depth,
            "by_depth": {
                k: (clean(v)[0] if v.dtype.kind == "f" else [int(x) for x in v.tolist()])
                for k, v in summary.items()
            },
            "pred_value": clean(self.pred_value),
            "pred_reward": clean(self.pred_reward),
            "search_value": clean(self.search_value),
            "return_value": clean(self.return_value),
            "target_reward": clean(self.target_reward),
        }


def _shift(values: np.ndarray, depth: int, fill_end: float | None) -> np.ndarray:
    """[T] per-position values -> [T, K+1] with out[t, k] = values[t+k]; at t+k = T `fill_end`
    (NaN when None), NaN past it."""
    length = len(values)
    t = np.arange(length)[:, None] + np.arange(depth + 1)[None, :]
    padded = np.concatenate(
        [np.asarray(values, np.float64), [np.nan if fill_end is None else fill_end]]
    )
    return np.where(t <= length, padded[np.minimum(t, length)], np.nan)


@torch.no_grad()
def diagnose(
    network: MuZeroNetwork,
    record: GameRecord,
    depth: int,
    discount: float = 1.0,
    td_steps: int = 0,
    two_player: bool | None = None,
    trained_depth: int | None = None,
    batch_size: int = 256,
) -> Diagnosis:
    """Unroll ``network`` ``depth`` steps from every position of ``record`` (see module doc).

    ``discount`` is the game's gamma (the per-ply sign flip of two-player games is applied here;
    ``two_player`` None: more than one player moved).
    """
    length = record.length
    if depth < 0:
        raise ValueError(f"depth must be >= 0, got {depth}")
    if two_player is None:
        two_player = record.num_players == 2
    pred_value = np.full((length, depth + 1), np.nan)
    pred_reward = np.full((length, depth + 1), np.nan)
    network.eval()
    device = next(iter(network.parameters()), torch.empty(0)).device
    actions = np.asarray(record.actions, np.int64)
    for lo in range(0, length, batch_size):
        starts = np.arange(lo, min(length, lo + batch_size))
        obs = torch.as_tensor(np.asarray(record.observations[starts]), device=device)
        out = network.initial_inference(obs)
        pred_value[starts, 0] = out.value.double().cpu().numpy()
        hidden = out.hidden
        for k in range(1, depth + 1):
            index = starts + k - 1  # the action a_{t+k-1} leading into position t+k
            real = index < length
            if not real.any():
                break
            step = torch.as_tensor(np.where(real, actions[np.minimum(index, length - 1)], 0))
            out = network.recurrent_inference(hidden, step.to(device))
            hidden = out.hidden
            rows = starts[real]
            pred_reward[rows, k] = out.reward.double().cpu().numpy()[real]
            pred_value[rows, k] = out.value.double().cpu().numpy()[real]
    # Position T of a cut game is not absorbing: nothing to compare its value with.
    t_plus_k = np.arange(length)[:, None] + np.arange(depth + 1)[None, :]
    at_end = t_plus_k == length
    returns = n_step_values(
        record.rewards,
        record.root_values,
        td_steps,
        ply_discount(discount, two_player),
        terminated=bool(record.terminated),
    )
    return_value = _shift(returns, depth, 0.0 if record.terminated else None)
    search_value = _shift(record.root_values, depth, None)
    rewards = np.concatenate([[np.nan], np.asarray(record.rewards, np.float64)])  # u_0 = none
    # u_{t+k} = rewards[t+k-1] = rewards_padded[t+k]; real up to t+k = T.
    target_reward = np.where(t_plus_k <= length, rewards[np.minimum(t_plus_k, length)], np.nan)
    target_reward[:, 0] = np.nan  # no reward target at k = 0 (the learner has none either)
    if not record.terminated:
        pred_value = np.where(at_end, np.nan, pred_value)
    return Diagnosis(
        pred_value=pred_value,
        pred_reward=pred_reward,
        search_value=search_value,
        return_value=return_value,
        target_reward=target_reward,
        trained_depth=trained_depth,
    )


def load_model(
    checkpoint: str | Path, record: GameRecord
) -> tuple[MuZeroNetwork, dict[str, Any], Any]:
    """(network, checkpoint payload, its RunConfig) for a checkpoint that fits ``record``.

    CheckpointError (one line) when the checkpoint is for another game, observation shape or
    action count, or its weights do not load into the network its config describes.
    """
    payload = load_checkpoint(checkpoint)
    where = payload["path"]
    game = str(payload.get("game", ""))
    if record.game and game and game != record.game:
        raise CheckpointError(
            f"{where}: checkpoint is for game {game!r}, but game {record.game_id!r} "
            f"is {record.game!r}"
        )
    obs_shape = tuple(int(s) for s in payload.get("observation_shape", ()))
    if obs_shape != tuple(record.observations.shape[1:]):
        raise CheckpointError(
            f"{where}: checkpoint expects observations {list(obs_shape)}, game "
            f"{record.game_id!r} has {list(record.observations.shape[1:])}"
        )
    num_actions = int(payload.get("num_actions", 0))
    if num_actions != record.num_actions:
        raise CheckpointError(
            f"{where}: checkpoint has {num_actions} actions, game {record.game_id!r} has "
            f"{record.num_actions}"
        )
    from muzero.evaluation.agent import agent_from_payload  # the API evaluation and play use, too

    agent = agent_from_payload(payload)
    network, config = agent.network, agent.config
    return network, payload, config


def format_diagnosis(diag: Diagnosis, title: str = "", max_starts: int = 40) -> str:
    """A text report: mean |error| per depth, then value and reward per start and depth."""
    summary = diag.by_depth()
    trained = diag.trained_depth
    lines = [title] if title else []
    lines.append(
        "value: model v^k from start t against the search value nu_{t+k} and the return "
        "z_{t+k}; reward: r^k against u_{t+k} = rewards[t+k-1] (all from the side to move)"
    )
    lines.append("  k    n  |v - search|  |v - return|  |r - reward|")

    def cell(x: float) -> str:
        return f"{x:12.4f}" if math.isfinite(x) else f"{'-':>12}"

    for k in range(diag.depth + 1):
        beyond = "*" if trained is not None and k > trained else " "
        lines.append(
            f"{k:>3}{beyond} {int(summary['count_return'][k]):>4}"
            f"  {cell(summary['value_vs_search'][k])}  {cell(summary['value_vs_return'][k])}"
            f"  {cell(summary['reward'][k])}"
        )
    if trained is not None and diag.depth > trained:
        lines.append(f"  * beyond the {trained} steps the network was trained to unroll")
    starts = min(len(diag.pred_value), max_starts)

    def grid(name: str, pred: np.ndarray, target: np.ndarray, first_k: int) -> None:
        lines.append("")
        lines.append(f"{name}: predicted/target, rows t (start), columns k (depth)")
        lines.append(
            "    t " + "".join(f"{'k=' + str(k):>16}" for k in range(first_k, diag.depth + 1))
        )
        for t in range(starts):
            cells = []
            for k in range(first_k, diag.depth + 1):
                p, q = pred[t, k], target[t, k]
                cells.append(
                    f"{p:+7.3f}/{q:+7.3f}" if math.isfinite(p) and math.isfinite(q) else
                    (f"{p:+7.3f}/{'-':>7}" if math.isfinite(p) else f"{'-':>15}")
                )  # fmt: skip
            lines.append(f"{t:>5} " + "".join(f"{c:>16}" for c in cells))
        if len(pred) > starts:
            lines.append(f"  ... {len(pred) - starts} more start positions (--json has all)")

    grid("value vs return", diag.pred_value, diag.return_value, 0)
    grid("reward", diag.pred_reward, diag.target_reward, 1)
    return "\n".join(lines)


def plot_errors(diag: Diagnosis, path: str | Path, title: str = "") -> Path:
    """Write a PNG of mean |error| against unroll depth k (value vs search and return, reward)."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display needed
    import matplotlib.pyplot as plt

    summary = diag.by_depth()
    k = np.arange(diag.depth + 1)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.plot(k, summary["value_vs_return"], "o-", label="value vs return z")
    ax.plot(k, summary["value_vs_search"], "s--", label="value vs search value")
    ax.plot(k[1:], summary["reward"][1:], "^-", label="reward vs recorded reward")
    if diag.trained_depth is not None and diag.trained_depth < diag.depth:
        ax.axvline(diag.trained_depth, color="grey", linestyle=":", label="trained unroll K")
    ax.set_xlabel("unroll depth k")
    ax.set_ylabel("mean |error|")
    ax.set_xticks(k)
    ax.set_title(title or "model error against unroll depth")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, format="png")
    plt.close(fig)
    return path
