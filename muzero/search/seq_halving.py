"""Sequential Halving at the root as a schedule of visit counts (Gumbel MuZero; FIDELITY G2, 8.8).

With m considered actions and a budget of n simulations, each phase gives every remaining action
max(1, floor(n / (ceil(log2 m) * m_phase))) more visits, then halves m_phase (never below 2). The
search never ranks actions explicitly: simulation k may only pick an action whose visit count
equals the k-th entry of the schedule, and the best-scoring such action is always one of the
survivors, so the halving happens on its own.
"""

from __future__ import annotations

import numpy as np


def considered_visit_sequence(num_considered: int, num_simulations: int) -> tuple[int, ...]:
    """The visit count an action needs to be picked at each of the n root simulations. [n]."""
    if num_considered <= 1:
        # One action takes every simulation: its count is the simulation index.
        return tuple(range(num_simulations))
    log2_m = (num_considered - 1).bit_length()  # ceil(log2 m) for m >= 2
    sequence: list[int] = []
    phase_size = num_considered
    visits = 0  # the count every surviving action has at the start of a round
    while len(sequence) < num_simulations:
        rounds = max(1, num_simulations // (log2_m * phase_size))
        for _ in range(rounds):
            sequence.extend([visits] * phase_size)
            visits += 1
        phase_size = max(2, phase_size // 2)
    return tuple(sequence[:num_simulations])


def considered_visit_table(max_num_considered: int, num_simulations: int) -> np.ndarray:
    """Row m is `considered_visit_sequence(m, n)` for m = 0..max. [max + 1, n] int32."""
    return np.array(
        [considered_visit_sequence(m, num_simulations) for m in range(max_num_considered + 1)],
        dtype=np.int32,
    ).reshape(max_num_considered + 1, num_simulations)
