"""The records the search exchanges with its caller: network outputs in, search statistics out."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class RootInference:
    """Network output at the B roots (h then f)."""

    value: np.ndarray  # [B] float32, for the player to move at the root
    prior_logits: np.ndarray  # [B, A] float32


@dataclass
class RecurrentInference:
    """Network output for one new node per root (g then f)."""

    reward: np.ndarray  # [B] float32, the reward of the player who took the action (the mover)
    value: np.ndarray  # [B] float32, for the player to move at the new node
    prior_logits: np.ndarray  # [B, A] float32
    # [B] float32 in [0, 1], 1 - P(the episode ended on this step) (mctx's per-step discount,
    # which the search multiplies into the edge's discount); None: the episode goes on (1)
    continuation: np.ndarray | None = None


# recurrent_fn(parent_node [B] int64, action [B] int64, new_node) -> RecurrentInference.
# The caller keeps its own hidden-state buffer [B, S+1, ...]: it reads the parent's hidden state at
# `parent_node`, runs dynamics and prediction, and stores the new state at index `new_node`
# (= simulation index + 1). The index arrays are fresh rows each call, so a caller may keep them.
RecurrentFn = Callable[[np.ndarray, np.ndarray, int], RecurrentInference]


@dataclass
class SearchResult:
    """Search statistics at the B roots."""

    visit_counts: np.ndarray  # [B, A] int32, root child visits; each row sums to num_simulations
    root_value: np.ndarray  # [B] float32, mean of all returns backed up into the root
    q_values: np.ndarray  # [B, A] float32, r + discount*sign*V(child) at the root; 0 if unvisited
    policy_target: np.ndarray  # [B, A] float32, visits (PUCT) or improved policy (Gumbel)
    action: np.ndarray  # [B] int64, the action to play
    network_value: np.ndarray  # [B] float32, f's value at the root, before any simulation


def check_inputs(
    root: RootInference, legal_mask: np.ndarray, discount: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate root inputs; return value [B] float64, logits [B, A] float64, legal [B, A] bool."""
    logits = np.asarray(root.prior_logits, dtype=np.float64)
    if logits.ndim != 2:
        raise ValueError(f"prior_logits must be [B, A], got shape {logits.shape}")
    value = np.asarray(root.value, dtype=np.float64).reshape(-1)
    legal = np.ascontiguousarray(legal_mask, dtype=np.bool_)
    if legal.shape != logits.shape or value.shape != logits.shape[:1]:
        raise ValueError(
            f"shapes disagree: value {value.shape}, prior_logits {logits.shape}, "
            f"legal_mask {legal.shape}"
        )
    if not legal.any(axis=1).all():
        raise ValueError("every root needs at least one legal action")
    if not 0.0 < discount <= 1.0:
        raise ValueError(f"discount must be in (0, 1], got {discount}")
    return value, logits, legal


def as_inference_arrays(
    out: RecurrentInference, batch: int, num_actions: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(reward [B], continuation [B], value [B], logits [B, A]) as contiguous float32 (the
    continuation 1 where out has none); copies only when needed."""
    reward = np.ascontiguousarray(out.reward, dtype=np.float32)
    value = np.ascontiguousarray(out.value, dtype=np.float32)
    logits = np.ascontiguousarray(out.prior_logits, dtype=np.float32)
    if out.continuation is None:
        continuation = np.ones(batch, np.float32)
    else:
        continuation = np.ascontiguousarray(out.continuation, dtype=np.float32)
    if (
        reward.shape != (batch,)
        or value.shape != (batch,)
        or continuation.shape != (batch,)
        or logits.shape != (batch, num_actions)
    ):
        raise ValueError(
            f"recurrent_fn returned reward {reward.shape}, continuation {continuation.shape}, "
            f"value {value.shape}, prior_logits {logits.shape}; expected ({batch},) for the "
            f"first three and ({batch}, {num_actions})"
        )
    return reward, continuation, value, logits
