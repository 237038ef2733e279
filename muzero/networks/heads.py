"""Scalar and categorical value/reward heads: the output size, the scalar read-out and the loss."""

from __future__ import annotations

import torch

from muzero.networks.support import scalar_to_support, support_to_scalar


class ScalarHead:
    """How a value or reward head is read and trained.

    - "scalar": one output squashed by tanh to [-1, 1], trained with MSE (board games, App. G).
    - "categorical": 2S+1 logits over the support of h(x), trained with cross-entropy against the
      two-hot target (Atari, App. F).
    """

    def __init__(self, kind: str, support_size: int, epsilon: float, step: float = 1.0):
        if kind not in ("scalar", "categorical"):
            raise ValueError(f"head kind must be 'scalar' or 'categorical', got {kind!r}")
        self.kind = kind
        self.support_size = support_size
        self.epsilon = epsilon
        self.step = step
        self.size = 1 if kind == "scalar" else 2 * support_size + 1

    def to_scalar(self, logits: torch.Tensor) -> torch.Tensor:
        """Head outputs [B, size] -> scalar predictions [B]."""
        if self.kind == "scalar":
            return torch.tanh(logits[..., 0])
        return support_to_scalar(logits, self.support_size, self.epsilon, self.step)

    def loss(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Per-sample loss [B] of head outputs [B, size] against raw scalar targets [B]."""
        if self.kind == "scalar":
            return (torch.tanh(logits[..., 0]) - target) ** 2
        target_probs = scalar_to_support(target, self.support_size, self.epsilon, self.step)
        return -(target_probs * torch.log_softmax(logits, dim=-1)).sum(-1)
