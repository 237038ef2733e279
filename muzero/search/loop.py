"""The simulation loop of PUCT and Gumbel: one fused kernel call and one model call per step."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .interface import RecurrentFn, as_inference_arrays
from .tree import Tree


def tree_arrays(tree: Tree) -> tuple[np.ndarray, ...]:
    """The tree's arrays in the order the kernels take them, one argument each.

    Not one NamedTuple: numba's dispatcher fingerprints its class and field names on every call
    (about 1 us, a tenth of a search at B = 1). Nor a plain tuple for the helpers: passed into an
    inlined helper, a tuple of this many arrays defeats reference-count pruning (see
    `_jit.njit_inline`).
    """
    return (
        tree.children_index, tree.children_visits, tree.children_q, tree.children_prior,
        tree.children_logprior, tree.node_visits, tree.node_value_sum, tree.node_reward,
        tree.node_continuation, tree.node_raw_value, tree.node_parent, tree.node_action,
        tree.root_legal, tree.minmax,
    )  # fmt: skip


def run_simulations(
    tree: Tree,
    recurrent_fn: RecurrentFn,
    num_simulations: int,
    simulate: Callable[..., None],
    params: tuple,
) -> tuple[np.ndarray, np.ndarray]:
    """Drive `simulate` (a fused kernel) through S simulations, one batched model call each.

    Returns the selected (parents, actions), both [S, B] int64: row k is what simulation k expanded.
    """
    batch, num_actions = tree.batch_size, tree.num_actions
    arrays = tree_arrays(tree)
    parents = np.zeros((num_simulations, batch), np.int64)
    actions = np.zeros((num_simulations, batch), np.int64)
    no_reward = np.zeros(batch, np.float32)
    no_logits = np.zeros((batch, num_actions), np.float32)
    simulate(
        *arrays, 0, parents[0], actions[0], no_reward, no_reward, no_reward, no_logits,
        parents[0], actions[0], True, *params,
    )  # fmt: skip
    for k in range(num_simulations):
        out = recurrent_fn(parents[k], actions[k], k + 1)
        reward, continuation, value, logits = as_inference_arrays(out, batch, num_actions)
        more = k + 1 < num_simulations
        nxt = k + 1 if more else k
        simulate(
            *arrays, k + 1, parents[k], actions[k], reward, continuation, value, logits,
            parents[nxt], actions[nxt], more, *params,
        )  # fmt: skip
    return parents, actions


def root_statistics(tree: Tree) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(visit_counts [B, A] int32, root_value [B] float32, q_values [B, A] float32) at the roots."""
    visits = tree.children_visits[:, 0, :].copy()
    root_value = (tree.node_value_sum[:, 0] / tree.node_visits[:, 0]).astype(np.float32)
    q_values = np.where(visits > 0, tree.children_q[:, 0, :], 0.0).astype(np.float32)
    return visits, root_value, q_values
