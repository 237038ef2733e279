"""MuZero's search: pUCT selection with min-max normalised Q (MuZero App. B; FIDELITY 3.1-3.13).

Decisions (FIDELITY 3.2, 3.4, 3.11, 9.2, 9.4):
- the root's own network value is backed up before the first simulation, so the root starts at
  N = 1 (MZU-pc, mctx), and the parent count in pUCT is the node's visit count
  N(s) = sum_b N(s, b) + 1 at every node, root and interior alike;
- ties in the pUCT score go to the lowest action index (deterministic, reproducible tests);
- the min-max statistics of each tree are seeded with `known_bounds` and updated during backup with
  every Q(s, a) = r + sign_discount * V(child) on the path, the values that are normalised;
- an unvisited child's value term is 0 (pc2), the tree minimum after normalisation, or with
  `unvisited_value = "parent"` the normalised mean value of its parent (EfficientZero, LightZero),
  which lets a search with a weak prior try siblings of a move that looks bad;
- illegal actions are excluded at the root only; interior nodes consider every action.
"""

from __future__ import annotations

import math

import numpy as np

from muzero.config import SearchConfig

from ._jit import njit, njit_inline
from .acting import sample_action, visit_policy
from .interface import RecurrentFn, RootInference, SearchResult, check_inputs
from .loop import root_statistics, run_simulations, tree_arrays
from .minmax import initial_bounds, minmax_affine
from .noise import add_dirichlet_noise
from .tree import NO_CHILD, backup, borrowed_tree, expand_node, init_root, masked_log_softmax
from .tree import sign_discount as _sign_discount


@njit_inline
def puct_coefficient(parent_visits: float, pb_c_init: float, pb_c_base: float) -> float:
    """c(N) = c1 + log((N + c2 + 1) / c2), the exploration weight of pUCT (FIDELITY 3.1, 8.3)."""
    return pb_c_init + math.log((parent_visits + pb_c_base + 1.0) / pb_c_base)


@njit_inline
def puct_exploration(parent_visits: float, pb_c_init: float, pb_c_base: float) -> float:
    """c(N) * sqrt(N): the part of the prior term shared by every child of one node."""
    return puct_coefficient(parent_visits, pb_c_init, pb_c_base) * math.sqrt(parent_visits)


@njit
def puct_exploration_table(max_visits: int, pb_c_init: float, pb_c_base: float) -> np.ndarray:
    """puct_exploration(N) for N = 0..max_visits, so selection needs no log or sqrt. [max + 1]."""
    table = np.empty(max_visits + 1, np.float64)
    for n in range(max_visits + 1):
        table[n] = puct_exploration(np.float64(n), pb_c_init, pb_c_base)
    return table


@njit_inline
def puct_score(q_normalized: float, prior: float, child_visits: float, exploration: float) -> float:
    """pUCT score Q_bar(s, a) + P(s, a) * exploration / (1 + N(s, a)) (FIDELITY 3.1)."""
    return q_normalized + prior * exploration / (1.0 + child_visits)


@njit_inline
def puct_select_action(
    b: int,
    node: int,
    children_visits: np.ndarray,
    children_q: np.ndarray,
    children_prior: np.ndarray,
    node_visits: np.ndarray,
    root_legal: np.ndarray,
    exploration_table: np.ndarray,
    q_shift: float,
    q_scale: float,
    unvisited_q: float,
) -> int:
    """argmax_a of the pUCT score at `node` of tree b; ties to the lowest index.

    `exploration_table` is `puct_exploration_table`; (q_shift, q_scale) is the tree's
    `minmax_affine`, fixed for the whole descent; `unvisited_q` is the normalised value term of
    unvisited children (0, or the node's own normalised mean value).
    """
    num_actions = children_visits.shape[2]
    exploration = exploration_table[node_visits[b, node]]
    at_root = node == 0
    best = -1
    best_score = -np.inf
    fallback = -1
    for a in range(num_actions):
        if at_root and not root_legal[b, a]:
            continue
        if fallback < 0:
            fallback = a
        visits = children_visits[b, node, a]
        q_bar = (children_q[b, node, a] - q_shift) * q_scale if visits > 0 else unvisited_q
        score = puct_score(q_bar, children_prior[b, node, a], np.float64(visits), exploration)
        if score > best_score:
            best_score = score
            best = a
    # Only NaN scores (a model emitting NaN) leave `best` unset; stay on a legal action regardless.
    return best if best >= 0 else fallback


@njit
def puct_simulate(
    children_index: np.ndarray,
    children_visits: np.ndarray,
    children_q: np.ndarray,
    children_prior: np.ndarray,
    children_logprior: np.ndarray,
    node_visits: np.ndarray,
    node_value_sum: np.ndarray,
    node_reward: np.ndarray,
    node_continuation: np.ndarray,
    node_raw_value: np.ndarray,
    node_parent: np.ndarray,
    node_action: np.ndarray,
    root_legal: np.ndarray,
    minmax: np.ndarray,
    new_node: int,
    parents: np.ndarray,
    actions: np.ndarray,
    reward: np.ndarray,
    continuation: np.ndarray,
    value: np.ndarray,
    logits: np.ndarray,
    next_parents: np.ndarray,
    next_actions: np.ndarray,
    select_next: bool,
    sign_discount: float,
    exploration_table: np.ndarray,
    unvisited_parent: bool,
) -> None:
    """Finish one simulation and start the next, tree by tree.

    If new_node > 0, expand `new_node` under (parents[b], actions[b]) with the model output
    (reward [B], continuation [B], value [B], logits [B, A]) and back it up. Then, if
    `select_next`, descend from the root by pUCT to the first unexpanded edge and write it to
    next_parents [B], next_actions [B].
    One fused pass keeps each tree's rows in cache between backup and the next descent.
    """
    batch = children_index.shape[0]
    for b in range(batch):
        if new_node > 0:
            expand_node(
                b, new_node, parents[b], actions[b], reward[b], continuation[b], value[b], logits,
                children_index, children_visits, children_q, children_prior, children_logprior,
                node_visits, node_value_sum, node_reward, node_continuation, node_raw_value,
                node_parent, node_action, False,
            )  # fmt: skip
            backup(
                b, new_node, np.float64(value[b]), sign_discount, children_visits, children_q,
                node_visits, node_value_sum, node_reward, node_continuation, node_parent,
                node_action, minmax, True,
            )  # fmt: skip
        if select_next:
            q_shift, q_scale = minmax_affine(minmax[b, 0], minmax[b, 1])
            node = 0
            while True:
                unvisited_q = 0.0
                if unvisited_parent:
                    # A node's mean value and its children's Q share the perspective of its mover.
                    mean = node_value_sum[b, node] / node_visits[b, node]
                    unvisited_q = (mean - q_shift) * q_scale
                action = puct_select_action(
                    b, node, children_visits, children_q, children_prior, node_visits, root_legal,
                    exploration_table, q_shift, q_scale, unvisited_q,
                )  # fmt: skip
                child = children_index[b, node, action]
                if child == NO_CHILD:
                    next_parents[b] = node
                    next_actions[b] = action
                    break
                node = child


def puct_search(
    root: RootInference,
    recurrent_fn: RecurrentFn,
    legal_mask: np.ndarray,
    config: SearchConfig,
    *,
    discount: float,
    two_player: bool,
    rng: np.random.Generator,
    temperature: float | np.ndarray = 1.0,
    add_noise: bool = True,
) -> SearchResult:
    """MuZero pUCT search from B roots; policy target = root visit distribution."""
    value, logits, legal = check_inputs(root, legal_mask, discount)
    batch, num_actions = logits.shape
    prior = np.exp(masked_log_softmax(logits, legal))
    if add_noise and config.root_exploration_fraction > 0.0:
        prior = add_dirichlet_noise(
            prior, legal, rng, config.root_dirichlet_alpha, config.root_exploration_fraction
        )
    lo, hi = initial_bounds(config.known_bounds)
    exploration_table = puct_exploration_table(
        config.num_simulations + 1, config.pb_c_init, config.pb_c_base
    )
    params = (
        _sign_discount(discount, two_player), exploration_table,
        config.unvisited_value == "parent",
    )  # fmt: skip
    with borrowed_tree(batch, config.num_simulations, num_actions, logprior=False) as tree:
        init_root(*tree_arrays(tree), prior, prior, value, legal, lo, hi, False)
        run_simulations(tree, recurrent_fn, config.num_simulations, puct_simulate, params)
        visits, root_value, q_values = root_statistics(tree)
    return SearchResult(
        visit_counts=visits,
        root_value=root_value,
        q_values=q_values,
        policy_target=visit_policy(visits),
        action=sample_action(visits, temperature, rng),
        network_value=value.astype(np.float32),
    )
