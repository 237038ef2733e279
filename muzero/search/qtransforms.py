"""Completed Q-values and the sigma transform of Gumbel MuZero (FIDELITY G4, G5, G6).

The kernels read one node's row of the [B, N, A] edge arrays in place, so every helper takes the
arrays plus (b, node) rather than a row view; the 1-D wrappers at the end serve callers and tests.
The helpers never call each other (see `_jit.njit_inline`): the kernel computes v_mix with
`mixed_value_at` and hands it to `sigma_completed_q_at`.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit, njit_inline

# Floor on the prior of a visited action: keeps the mixed value finite when every visited action
# has a prior that underflowed to 0 (mctx does the same).
_TINY = np.finfo(np.float64).tiny
# Default smallest range that min-max rescaling divides by (mctx's epsilon).
RESCALE_EPSILON = 1e-8


@njit_inline
def mixed_value_at(
    raw_value: float,
    children_q: np.ndarray,
    children_visits: np.ndarray,
    children_prior: np.ndarray,
    b: int,
    node: int,
) -> float:
    """v_mix = (v_hat + sum_b N(b) * sum_{N(a)>0} pi(a) q(a) / sum_{N(a)>0} pi(a)) / (1 + sum N).

    The value that completes the Q of unvisited actions (G5); v_hat itself when nothing is visited.
    """
    total_visits = 0
    sum_prior = 0.0
    sum_prior_q = 0.0
    for a in range(children_q.shape[2]):
        visits = children_visits[b, node, a]
        if visits > 0:
            total_visits += visits
            prior = max(children_prior[b, node, a], _TINY)
            sum_prior += prior
            sum_prior_q += prior * children_q[b, node, a]
    if total_visits == 0:
        return raw_value
    return (raw_value + total_visits * (sum_prior_q / sum_prior)) / (total_visits + 1)


@njit_inline
def sigma_completed_q_at(
    v_mix: float,
    children_q: np.ndarray,
    children_visits: np.ndarray,
    children_prior: np.ndarray,
    legal: np.ndarray,
    b: int,
    node: int,
    use_mask: bool,
    maxvisit_init: float,
    value_scale: float,
    rescale: bool,
    rescale_epsilon: float,
    out: np.ndarray,
) -> None:
    """out[a] = sigma(completedQ(a)) = (maxvisit_init + max_b N(b)) * value_scale * completedQ(a).

    completedQ is q(a) where visited and v_mix (`mixed_value_at`) elsewhere (G5); with `rescale`
    it is first min-max rescaled to [0, 1] over the node's actions (G4), over the legal ones
    (`legal[b]`) when `use_mask` (the root), dividing by at least `rescale_epsilon`. [A].
    """
    num_actions = children_q.shape[2]
    lo = np.inf
    hi = -np.inf
    max_visits = 0
    for a in range(num_actions):
        visits = children_visits[b, node, a]
        completed = children_q[b, node, a] if visits > 0 else v_mix
        out[a] = completed
        if use_mask and not legal[b, a]:
            continue
        lo = min(lo, completed)
        hi = max(hi, completed)
        max_visits = max(max_visits, visits)
    scale = (maxvisit_init + max_visits) * value_scale
    if rescale:
        inv_range = 1.0 / max(hi - lo, rescale_epsilon)
        for a in range(num_actions):
            out[a] = (out[a] - lo) * inv_range * scale
    else:
        for a in range(num_actions):
            out[a] *= scale


@njit_inline
def improved_policy_at(
    children_logprior: np.ndarray,
    sigma: np.ndarray,
    legal: np.ndarray,
    b: int,
    node: int,
    use_mask: bool,
    out: np.ndarray,
) -> None:
    """out = pi' = softmax(log pi + sigma(completedQ)) over the actions (legal ones if use_mask).

    The improved policy of G6. [A].
    """
    num_actions = sigma.shape[0]
    top = -np.inf
    for a in range(num_actions):
        if use_mask and not legal[b, a]:
            out[a] = -np.inf
        else:
            out[a] = children_logprior[b, node, a] + sigma[a]
        top = max(top, out[a])
    total = 0.0
    for a in range(num_actions):
        e = math.exp(out[a] - top)
        out[a] = e
        total += e
    inv_total = 1.0 / total
    for a in range(num_actions):
        out[a] *= inv_total


# 1-D entry points: one node given as plain [A] arrays.


@njit
def _sigma_1d(
    raw_value: float,
    q: np.ndarray,
    visits: np.ndarray,
    prior: np.ndarray,
    legal: np.ndarray,
    maxvisit_init: float,
    value_scale: float,
    rescale: bool,
    rescale_epsilon: float,
) -> np.ndarray:
    out = np.empty(q.shape[2], np.float64)
    v_mix = mixed_value_at(raw_value, q, visits, prior, 0, 0)
    sigma_completed_q_at(
        v_mix, q, visits, prior, legal, 0, 0, True, maxvisit_init, value_scale, rescale,
        rescale_epsilon, out,
    )  # fmt: skip
    return out


def _node_arrays(
    q: np.ndarray, visits: np.ndarray, prior: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.ascontiguousarray(q, np.float64).reshape(1, 1, -1),
        np.ascontiguousarray(visits, np.int32).reshape(1, 1, -1),
        np.ascontiguousarray(prior, np.float64).reshape(1, 1, -1),
    )


@njit
def _mixed_value_1d(
    raw_value: float, q: np.ndarray, visits: np.ndarray, prior: np.ndarray
) -> float:
    return mixed_value_at(raw_value, q, visits, prior, 0, 0)


def mixed_value(raw_value: float, q: np.ndarray, visits: np.ndarray, prior: np.ndarray) -> float:
    """v_mix of one node from its network value and [A] arrays of Q, visit counts and priors."""
    return float(_mixed_value_1d(float(raw_value), *_node_arrays(q, visits, prior)))


def sigma_completed_q(
    raw_value: float,
    q: np.ndarray,
    visits: np.ndarray,
    prior: np.ndarray,
    *,
    maxvisit_init: float,
    value_scale: float,
    rescale: bool,
    rescale_epsilon: float = RESCALE_EPSILON,
    legal: np.ndarray | None = None,
) -> np.ndarray:
    """sigma(completedQ) of one node from [A] arrays, over the `legal` actions if given. -> [A]."""
    q3, visits3, prior3 = _node_arrays(q, visits, prior)
    legal2 = np.ones((1, q3.shape[2]), np.bool_) if legal is None else legal.reshape(1, -1)
    return _sigma_1d(
        float(raw_value), q3, visits3, prior3, np.ascontiguousarray(legal2, np.bool_),
        maxvisit_init, value_scale, rescale, float(rescale_epsilon),
    )  # fmt: skip
