"""Preallocated search trees for B roots at once, and the expansion and backup that grow them.

Node id = simulation index: node 0 is the root and simulation k creates node k + 1, so a search of S
simulations needs N = S + 1 nodes per root. Edge statistics live in [B, N, A] arrays indexed by
(root, parent node, action), so selection reads one contiguous row per node.

Sign convention (mctx): every stored value is from the perspective of the player to move at that
node, and a child seen from its parent is scaled by `sign_discount` = discount (single player) or
-discount (two-player alternating zero-sum) and by the model's continuation c on that edge (mctx's
per-step discount: 1 - P(the episode ended there) from a termination head, else 1), so
Q(s, a) = r + sign_discount * c * V(child).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ._jit import njit, njit_inline
from .minmax import minmax_update

NO_CHILD = -1


@dataclass
class Tree:
    """Search statistics of B trees with N = num_simulations + 1 nodes and A actions each."""

    children_index: np.ndarray  # [B, N, A] int32, child node id, NO_CHILD if not expanded
    children_visits: np.ndarray  # [B, N, A] int32, N(s, a)
    children_q: np.ndarray  # [B, N, A] float64, Q(s, a) = r + sign_discount * V(child)
    children_prior: np.ndarray  # [B, N, A] float64, P(s, a) = softmax(logits)
    children_logprior: np.ndarray  # [B, N, A] float64 log P(s, a) (Gumbel), or [1, 1, 1] unused
    node_visits: np.ndarray  # [B, N] int32
    node_value_sum: np.ndarray  # [B, N] float64, sum of returns backed up into the node
    node_reward: np.ndarray  # [B, N] float64, reward on the edge into the node, for its mover
    node_continuation: np.ndarray  # [B, N] float64, c on the edge into the node (1 at the root)
    node_raw_value: np.ndarray  # [B, N] float64, the network's value of the node
    node_parent: np.ndarray  # [B, N] int32, -1 at the root
    node_action: np.ndarray  # [B, N] int32, action from the parent, -1 at the root
    root_legal: np.ndarray  # [B, A] bool
    minmax: np.ndarray  # [B, 2] float64, (min, max) of Q over each tree (PUCT)

    @property
    def batch_size(self) -> int:
        """B."""
        return self.children_index.shape[0]

    @property
    def num_actions(self) -> int:
        """A."""
        return self.children_index.shape[2]


def make_tree(batch: int, num_simulations: int, num_actions: int, *, logprior: bool) -> Tree:
    """Allocate (uninitialised) arrays for B trees; `init_root` and `expand_node` fill them."""
    shape3 = (batch, num_simulations + 1, num_actions)
    shape2 = shape3[:2]
    return Tree(
        children_index=np.empty(shape3, np.int32),
        children_visits=np.empty(shape3, np.int32),
        children_q=np.empty(shape3, np.float64),
        children_prior=np.empty(shape3, np.float64),
        children_logprior=np.empty(shape3 if logprior else (1, 1, 1), np.float64),
        node_visits=np.empty(shape2, np.int32),
        node_value_sum=np.empty(shape2, np.float64),
        node_reward=np.empty(shape2, np.float64),
        node_continuation=np.empty(shape2, np.float64),
        node_raw_value=np.empty(shape2, np.float64),
        node_parent=np.empty(shape2, np.int32),
        node_action=np.empty(shape2, np.int32),
        root_legal=np.empty((batch, num_actions), np.bool_),
        minmax=np.empty((batch, 2), np.float64),
    )


_workspace = threading.local()
# Trees up to this size stay cached between searches; bigger ones are not worth pinning in memory.
_MAX_CACHED_BYTES = 64 << 20
_MAX_CACHED_TREES = 4


def _tree_bytes(batch: int, num_simulations: int, num_actions: int) -> int:
    """Approximate bytes of one tree: three float64 and two int32 [B, N, A] arrays dominate."""
    return batch * (num_simulations + 1) * num_actions * (3 * 8 + 2 * 4)


@contextmanager
def borrowed_tree(
    batch: int, num_simulations: int, num_actions: int, *, logprior: bool
) -> Iterator[Tree]:
    """A tree from this thread's workspace, reused by later searches of the same shape.

    Fresh arrays of a few MiB cost a page fault per 4 KiB on first touch, a sizeable part of a
    search at B = 256; reusing trees avoids that. Results must be copied out before the block
    ends. A search started inside another search on the same thread gets its own arrays, and so
    does a tree over `_MAX_CACHED_BYTES`.
    """
    key = (batch, num_simulations, num_actions, logprior)
    cache: dict = getattr(_workspace, "trees", None) or {}
    _workspace.trees = cache
    busy: set = getattr(_workspace, "busy", None) or set()
    _workspace.busy = busy
    if key in busy or _tree_bytes(batch, num_simulations, num_actions) > _MAX_CACHED_BYTES:
        yield make_tree(batch, num_simulations, num_actions, logprior=logprior)
        return
    if key not in cache:
        if len(cache) >= _MAX_CACHED_TREES:
            cache.clear()
        cache[key] = make_tree(batch, num_simulations, num_actions, logprior=logprior)
    busy.add(key)
    try:
        yield cache[key]
    finally:
        busy.discard(key)


def masked_log_softmax(logits: np.ndarray, legal: np.ndarray) -> np.ndarray:
    """log softmax over the legal actions of each row; -inf on illegal ones. [B, A] -> [B, A]."""
    masked = np.where(legal, logits, -np.inf)
    masked = masked - masked.max(axis=1, keepdims=True)
    with np.errstate(divide="ignore"):
        return masked - np.log(np.exp(masked).sum(axis=1, keepdims=True))


@njit
def init_root(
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
    prior: np.ndarray,
    logprior: np.ndarray,
    value: np.ndarray,
    legal: np.ndarray,
    bound_lo: float,
    bound_hi: float,
    store_logprior: bool,
) -> None:
    """Expand node 0 of every tree with `prior` [B, A] and back up the root's own `value` [B].

    The root thus starts at N = 1 with value sum v (MZU-pc, mctx; FIDELITY 3.11), so the prior term
    of pUCT is already non-zero on the first simulation and the root value includes v (3.12).
    """
    batch, num_actions = prior.shape
    for b in range(batch):
        for a in range(num_actions):
            children_index[b, 0, a] = NO_CHILD
            children_visits[b, 0, a] = 0
            children_q[b, 0, a] = 0.0
            children_prior[b, 0, a] = prior[b, a]
            if store_logprior:
                children_logprior[b, 0, a] = logprior[b, a]
            root_legal[b, a] = legal[b, a]
        node_visits[b, 0] = 1
        node_value_sum[b, 0] = value[b]
        node_reward[b, 0] = 0.0
        node_continuation[b, 0] = 1.0
        node_raw_value[b, 0] = value[b]
        node_parent[b, 0] = -1
        node_action[b, 0] = -1
        minmax[b, 0] = bound_lo
        minmax[b, 1] = bound_hi


@njit_inline
def expand_node(
    b: int,
    node: int,
    parent: int,
    action: int,
    reward: float,
    continuation: float,
    value: float,
    logits: np.ndarray,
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
    store_logprior: bool,
) -> None:
    """Attach `node` under (parent, action) of tree b: N = 0, priors softmax(logits[b]) (3.6).

    `logits` is the whole [B, A] model output; rows are indexed in place because slicing a row view
    per node costs more than the softmax.
    """
    children_index[b, parent, action] = node
    node_parent[b, node] = parent
    node_action[b, node] = action
    node_reward[b, node] = reward
    node_continuation[b, node] = continuation
    node_raw_value[b, node] = value
    node_visits[b, node] = 0
    node_value_sum[b, node] = 0.0
    num_actions = logits.shape[1]
    top = -np.inf
    for a in range(num_actions):
        children_index[b, node, a] = NO_CHILD
        children_visits[b, node, a] = 0
        children_q[b, node, a] = 0.0
        if logits[b, a] > top:
            top = logits[b, a]
    # Shift by the max so that exp cannot overflow. The log prior comes from the logits, not from
    # log(prior), so it stays finite where the prior underflows to 0. (Reading `logits` in a third
    # loop would defeat numba's reference-count pruning, hence the shape of these loops.)
    total = 0.0
    for a in range(num_actions):
        shifted = np.float64(logits[b, a]) - top
        e = math.exp(shifted)
        children_prior[b, node, a] = e
        total += e
        if store_logprior:
            children_logprior[b, node, a] = shifted
    inv_total = 1.0 / total
    log_total = math.log(total)
    for a in range(num_actions):
        children_prior[b, node, a] *= inv_total
        if store_logprior:
            children_logprior[b, node, a] -= log_total


@njit_inline
def backup(
    b: int,
    leaf: int,
    value: float,
    sign_discount: float,
    children_visits: np.ndarray,
    children_q: np.ndarray,
    node_visits: np.ndarray,
    node_value_sum: np.ndarray,
    node_reward: np.ndarray,
    node_continuation: np.ndarray,
    node_parent: np.ndarray,
    node_action: np.ndarray,
    minmax: np.ndarray,
    track_minmax: bool,
) -> None:
    """Back the leaf value up to the root of tree b (FIDELITY 3.7, two-player sign 3.8).

    Walking leaf -> root, each node adds the return G seen from its own player to move, then
    G <- r + sign_discount * c * G, c the node's continuation. The edge into each node gets
    Q = r + sign_discount * c * V(node) and, for PUCT, that Q updates the tree's min-max
    statistics (the value that pUCT normalises; MG's choice, FIDELITY 3.4 / 9.4).
    """
    node = leaf
    g = value
    while True:
        node_value_sum[b, node] += g
        node_visits[b, node] += 1
        parent = node_parent[b, node]
        if parent < 0:
            return
        action = node_action[b, node]
        reward = node_reward[b, node]
        edge_discount = sign_discount * node_continuation[b, node]
        q = reward + edge_discount * (node_value_sum[b, node] / node_visits[b, node])
        children_q[b, parent, action] = q
        children_visits[b, parent, action] += 1
        if track_minmax:
            minmax_update(minmax, b, q)
        g = reward + edge_discount * g
        node = parent


def sign_discount(discount: float, two_player: bool) -> float:
    """The factor from a child's value to its parent's: -discount for two players, else discount."""
    return -discount if two_player else discount
