"""Batched tree search over B roots at once: MuZero's PUCT and Gumbel MuZero.

    result = search(root, recurrent_fn, legal_mask, config,
                    discount=0.997, two_player=False, rng=rng)

`root` holds the network's value [B] and prior logits [B, A] at the roots, and
`recurrent_fn(parent_node, action, new_node)` runs the model on one new node per root (see
`interface.py`). Trees live in preallocated [B, S+1, A] arrays; numba-compiled kernels do the
per-tree work, with one batched model call per simulation. Values follow the mctx sign convention:
two-player zero-sum games negate a child's value seen from its parent, and a reward belongs to the
player who moved. The decisions where the papers leave a choice are listed in `puct.py` and
`gumbel.py`.
"""

from __future__ import annotations

import numpy as np

from muzero.config import SearchConfig

from .gumbel import gumbel_search
from .interface import RecurrentFn, RecurrentInference, RootInference, SearchResult
from .puct import puct_search

__all__ = [
    "RecurrentFn",
    "RecurrentInference",
    "RootInference",
    "SearchResult",
    "gumbel_search",
    "puct_search",
    "search",
]


def search(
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
    """Run `config.algorithm` ("puct" or "gumbel") from B roots; legal_mask is [B, A] bool."""
    if config.algorithm == "puct":
        algorithm = puct_search
    elif config.algorithm == "gumbel":
        algorithm = gumbel_search
    else:
        raise ValueError(
            f"unknown search algorithm {config.algorithm!r}; expected 'puct' or 'gumbel'"
        )
    return algorithm(
        root, recurrent_fn, legal_mask, config, discount=discount, two_player=two_player, rng=rng,
        temperature=temperature, add_noise=add_noise,
    )  # fmt: skip
