"""Gumbel MuZero search (Danihelka et al. 2022; FIDELITY 6.1 G1-G7).

At the root: Gumbel-Top-k sampling of m = min(max_num_considered_actions, #legal) actions and
Sequential Halving among them, scored by g(a) + log pi(a) + sigma(completedQ(a)) (G1, G2). Inside
the tree: the deterministic rule argmax_a [pi'(a) - N(a) / (1 + sum_b N(b))] (G7). The policy target
is pi' = softmax(log pi + sigma(completedQ)) over the legal actions (G6); the action is the
best-scoring root action among the most visited (G3).

Decisions:
- `add_noise=False` sets the Gumbel noise to 0 (mctx's gumbel_scale = 0, for evaluation); there is
  never Dirichlet noise (G1);
- `temperature` T scales g in the final choice: argmax of T g + log pi + sigma among the most
  visited samples softmax((log pi + sigma) / T) where those actions tie on visits, so T = 1 is
  the paper's (a sample of the improved policy), T = 0 is greedy, and the Atari schedule's
  0.5 and 0.25 (FIDELITY 3.13) sharpen it as they sharpen PUCT's visit sampling;
- at the root, completed Q is min-max rescaled over the legal actions only (mctx also counts the
  v_mix of illegal actions, which matters only once every legal action is visited);
- the root starts at N = 1 with its own network value, as for PUCT; ties go to the lowest index;
- Q is normalised per node as above, so `known_bounds`, `pb_c_*` and the Dirichlet settings of
  SearchConfig play no part here.
"""

from __future__ import annotations

import math

import numpy as np

from muzero.config import SearchConfig

from ._jit import njit, njit_inline
from .acting import temperatures
from .interface import RecurrentFn, RootInference, SearchResult, check_inputs
from .loop import root_statistics, run_simulations, tree_arrays
from .noise import gumbel_noise
from .qtransforms import improved_policy_at, mixed_value_at, sigma_completed_q_at
from .seq_halving import considered_visit_table
from .tree import NO_CHILD, backup, borrowed_tree, expand_node, init_root, masked_log_softmax
from .tree import sign_discount as _sign_discount

# mctx's floor on root scores, so that a -inf log prior never meets a +inf.
_LOW_SCORE = -1e9


@njit_inline
def gumbel_root_action(
    b: int,
    considered_visit: int,
    gumbel: np.ndarray,
    children_visits: np.ndarray,
    children_logprior: np.ndarray,
    root_legal: np.ndarray,
    sigma: np.ndarray,
) -> int:
    """The Sequential Halving choice at the root of tree b (G2).

    argmax of g + log pi + sigma over the legal actions whose visit count equals
    `considered_visit`; `sigma` [A] is the root's sigma(completedQ).
    """
    best = -1
    best_score = -np.inf
    fallback = -1
    fallback_score = -np.inf
    for a in range(children_visits.shape[2]):
        if not root_legal[b, a]:
            continue
        score = max(gumbel[b, a] + children_logprior[b, 0, a] + sigma[a], _LOW_SCORE)
        if score > fallback_score or fallback < 0:
            fallback_score = score
            fallback = a
        if children_visits[b, 0, a] == considered_visit and score > best_score:
            best_score = score
            best = a
    # The schedule always leaves a candidate; the fallback only guards against NaN model output.
    return best if best >= 0 else fallback


@njit_inline
def gumbel_interior_action(
    b: int,
    node: int,
    children_visits: np.ndarray,
    children_logprior: np.ndarray,
    node_visits: np.ndarray,
    sigma: np.ndarray,
    scratch: np.ndarray,
) -> int:
    """argmax_a [pi'(a) - N(a) / (1 + sum_b N(b))] at an interior node (G7); lowest index on ties.

    pi' = softmax(log pi + sigma) as in `improved_policy_at`, fused with the argmax; sum_b N(b) is
    N(node) - 1 because a node's first visit is its own expansion. sigma [A] = sigma(completedQ).
    """
    num_actions = sigma.shape[0]
    top = -np.inf
    for a in range(num_actions):
        x = children_logprior[b, node, a] + sigma[a]
        scratch[a] = x
        top = max(top, x)
    total = 0.0
    for a in range(num_actions):
        e = math.exp(scratch[a] - top)
        scratch[a] = e
        total += e
    inv_total = 1.0 / total
    inv_visits = 1.0 / node_visits[b, node]
    best = 0
    best_score = -np.inf
    for a in range(num_actions):
        score = scratch[a] * inv_total - children_visits[b, node, a] * inv_visits
        if score > best_score:
            best_score = score
            best = a
    return best


@njit
def gumbel_simulate(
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
    gumbel: np.ndarray,
    considered_table: np.ndarray,
    num_considered: np.ndarray,
    maxvisit_init: float,
    value_scale: float,
    rescale: bool,
    rescale_epsilon: float,
    sigma: np.ndarray,
    policy: np.ndarray,
) -> None:
    """Finish one simulation and start the next, tree by tree (the Gumbel twin of puct_simulate).

    gumbel [B, A] is the root noise, considered_table [M + 1, S] the Sequential Halving schedule
    and num_considered [B] each root's m. Simulation index = new_node = the root's child visits.
    sigma [A] and policy [A] are scratch space, passed in because an allocation here would keep
    numba from pruning reference counting in the loop.
    """
    batch = children_index.shape[0]
    for b in range(batch):
        if new_node > 0:
            expand_node(
                b, new_node, parents[b], actions[b], reward[b], continuation[b], value[b], logits,
                children_index, children_visits, children_q, children_prior, children_logprior,
                node_visits, node_value_sum, node_reward, node_continuation, node_raw_value,
                node_parent, node_action, True,
            )  # fmt: skip
            backup(
                b, new_node, np.float64(value[b]), sign_discount, children_visits, children_q,
                node_visits, node_value_sum, node_reward, node_continuation, node_parent,
                node_action, minmax, False,
            )  # fmt: skip
        if not select_next:
            continue
        # Sequential Halving at the root, G7 below it, down to the first unexpanded edge.
        node = 0
        while True:
            at_root = node == 0
            v_mix = mixed_value_at(
                node_raw_value[b, node], children_q, children_visits, children_prior, b, node
            )
            sigma_completed_q_at(
                v_mix, children_q, children_visits, children_prior, root_legal, b, node, at_root,
                maxvisit_init, value_scale, rescale, rescale_epsilon, sigma,
            )  # fmt: skip
            if at_root:
                action = gumbel_root_action(
                    b, considered_table[num_considered[b], new_node], gumbel, children_visits,
                    children_logprior, root_legal, sigma,
                )  # fmt: skip
            else:
                action = gumbel_interior_action(
                    b, node, children_visits, children_logprior, node_visits, sigma, policy
                )
            child = children_index[b, node, action]
            if child == NO_CHILD:
                next_parents[b] = node
                next_actions[b] = action
                break
            node = child


@njit
def gumbel_root_outputs(
    children_visits: np.ndarray,
    children_q: np.ndarray,
    children_prior: np.ndarray,
    children_logprior: np.ndarray,
    node_raw_value: np.ndarray,
    root_legal: np.ndarray,
    gumbel: np.ndarray,
    noise_weight: np.ndarray,
    maxvisit_init: float,
    value_scale: float,
    rescale: bool,
    rescale_epsilon: float,
    policy_target: np.ndarray,
    action: np.ndarray,
) -> None:
    """Fill policy_target [B, A] with pi' over the legal actions (G6) and action [B] by G3.

    G3: among the legal actions with the most visits, argmax of T g + log pi + sigma(completedQ),
    with T = noise_weight[b] [B] the acting temperature (0: greedy).
    """
    batch, _, num_actions = children_visits.shape
    sigma = np.empty(num_actions, np.float64)
    policy = np.empty(num_actions, np.float64)
    for b in range(batch):
        v_mix = mixed_value_at(
            node_raw_value[b, 0], children_q, children_visits, children_prior, b, 0
        )
        sigma_completed_q_at(
            v_mix, children_q, children_visits, children_prior, root_legal, b, 0, True,
            maxvisit_init, value_scale, rescale, rescale_epsilon, sigma,
        )  # fmt: skip
        improved_policy_at(children_logprior, sigma, root_legal, b, 0, True, policy)
        most = -1
        for a in range(num_actions):
            policy_target[b, a] = policy[a]
            if root_legal[b, a]:
                most = max(most, children_visits[b, 0, a])
        best = -1
        best_score = -np.inf
        for a in range(num_actions):
            if not root_legal[b, a] or children_visits[b, 0, a] != most:
                continue
            noise = noise_weight[b] * gumbel[b, a] if noise_weight[b] > 0.0 else 0.0
            score = max(noise + children_logprior[b, 0, a] + sigma[a], _LOW_SCORE)
            if best < 0 or score > best_score:
                best_score = score
                best = a
        action[b] = best


def gumbel_search(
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
    """Gumbel MuZero search from B roots; policy target = improved policy pi'."""
    value, logits, legal = check_inputs(root, legal_mask, discount)
    batch, num_actions = logits.shape
    num_simulations = config.num_simulations
    noise_weight = temperatures(temperature, batch)
    logprior = masked_log_softmax(logits, legal)
    prior = np.exp(logprior)
    scale = config.gumbel_scale if add_noise else 0.0
    gumbel = gumbel_noise(rng, (batch, num_actions), scale) if scale > 0.0 else np.zeros_like(prior)
    max_considered = min(config.max_num_considered_actions, num_actions)
    num_considered = np.minimum(legal.sum(axis=1), max_considered).astype(np.int32)
    table = considered_visit_table(max_considered, num_simulations)
    params = (
        _sign_discount(discount, two_player), gumbel, table, num_considered,
        config.maxvisit_init, config.value_scale, config.rescale_values, config.rescale_epsilon,
        np.empty(num_actions), np.empty(num_actions),
    )  # fmt: skip
    policy_target = np.empty((batch, num_actions), np.float32)
    action = np.empty(batch, np.int64)
    with borrowed_tree(batch, num_simulations, num_actions, logprior=True) as tree:
        init_root(*tree_arrays(tree), prior, logprior, value, legal, 0.0, 0.0, True)
        run_simulations(tree, recurrent_fn, num_simulations, gumbel_simulate, params)
        gumbel_root_outputs(
            tree.children_visits, tree.children_q, tree.children_prior, tree.children_logprior,
            tree.node_raw_value, tree.root_legal, gumbel, noise_weight, config.maxvisit_init,
            config.value_scale, config.rescale_values, config.rescale_epsilon, policy_target,
            action,
        )  # fmt: skip
        visits, root_value, q_values = root_statistics(tree)
    return SearchResult(
        visit_counts=visits,
        root_value=root_value,
        q_values=q_values,
        policy_target=policy_target,
        action=action,
        network_value=value.astype(np.float32),
    )
