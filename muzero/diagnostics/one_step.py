"""The model's one-step Q of every action: Q(s, a) = r + d * c * v(g(h(s), a)), for the mover.

r, v and the continuation c (1 without a termination head) come from g and f after one step of
the dynamics, as the search backs values up from a child it has expanded once. d is the discount,
negated in two-player games, where v is from the side to move at the child: the opponent.
"""

from __future__ import annotations

import numpy as np
import torch

from muzero.networks import MuZeroNetwork
from muzero.replay.targets import ply_discount

# Positions per forward pass: each becomes A rows of the recurrent inference.
CHUNK = 256


def one_step_q(
    network: MuZeroNetwork, observation: np.ndarray, discount: float, two_player: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(f's policy logits [N, A], one-step Q [N, A]) of observations [N, *obs_shape]."""
    d = ply_discount(discount, two_player)
    num_actions = network.num_actions
    device = next(network.parameters()).device
    logits, q = [], []
    with torch.inference_mode():
        for start in range(0, len(observation), CHUNK):
            chunk = torch.as_tensor(observation[start : start + CHUNK], device=device)
            root = network.initial_inference(chunk)
            n = chunk.shape[0]
            hidden = root.hidden.repeat_interleave(num_actions, dim=0)  # [n * A, *latent]
            actions = torch.arange(num_actions, device=device).repeat(n)
            step = network.recurrent_inference(hidden, actions)  # row i * A + a: a from i
            value = step.value if step.continuation is None else step.continuation * step.value
            logits.append(root.policy_logits.float().cpu().numpy())
            q.append((step.reward + d * value).view(n, num_actions).float().cpu().numpy())
    if not logits:
        return np.zeros((0, num_actions), np.float32), np.zeros((0, num_actions), np.float32)
    return np.concatenate(logits), np.concatenate(q)
