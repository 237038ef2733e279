"""Value and reward transforms: h(x), its inverse, and the two-hot categorical projection.

MuZero App. F (FIDELITY 2.1-2.4): targets are squashed by h(x) = sign(x)(sqrt(|x|+1) - 1) + eps*x
(Pohlen et al. 2018), projected onto an integer support -S..S by two-hot weights, and predicted
with a softmax over 2S+1 bins; the scalar prediction is h^-1 of the softmax expectation.
`step` spaces the bins at step * (-S..S) instead (the paper: 1); a game whose values all lie
below h^-1(1) = 3 (MinAtar) otherwise has every target between the two bins 0 and 1.
"""

from __future__ import annotations

import torch


def scalar_transform(x: torch.Tensor, epsilon: float = 0.001) -> torch.Tensor:
    """h(x) = sign(x)(sqrt(|x| + 1) - 1) + eps*x, elementwise."""
    return torch.sign(x) * (torch.sqrt(torch.abs(x) + 1.0) - 1.0) + epsilon * x


def inverse_scalar_transform(y: torch.Tensor, epsilon: float = 0.001) -> torch.Tensor:
    """h^-1(y), the exact inverse of `scalar_transform` (Pohlen et al. 2018, Prop. A.2)."""
    if epsilon == 0.0:
        return torch.sign(y) * ((torch.abs(y) + 1.0) ** 2 - 1.0)
    root = torch.sqrt(1.0 + 4.0 * epsilon * (torch.abs(y) + 1.0 + epsilon))
    return torch.sign(y) * (((root - 1.0) / (2.0 * epsilon)) ** 2 - 1.0)


def two_hot(y: torch.Tensor, support_size: int, step: float = 1.0) -> torch.Tensor:
    """Project transformed scalars y [...] onto bins step * (-S..S): [..., 2S+1] weights that
    sum to 1.

    y / step is clipped to [-S, S]; weight 1 - frac goes to its floor and frac to the bin above.
    """
    y = (y / step).clamp(-support_size, support_size)
    low = torch.floor(y)
    frac = y - low
    low_index = (low + support_size).long()
    high_index = (low_index + 1).clamp(max=2 * support_size)
    out = torch.zeros(*y.shape, 2 * support_size + 1, dtype=y.dtype, device=y.device)
    out.scatter_add_(-1, low_index.unsqueeze(-1), (1.0 - frac).unsqueeze(-1))
    out.scatter_add_(-1, high_index.unsqueeze(-1), frac.unsqueeze(-1))
    return out


def scalar_to_support(
    x: torch.Tensor, support_size: int, epsilon: float = 0.001, step: float = 1.0
) -> torch.Tensor:
    """Raw scalar targets x [...] -> two-hot categorical targets [..., 2S+1] after h(x)."""
    return two_hot(scalar_transform(x, epsilon), support_size, step)


def support_to_scalar(
    logits: torch.Tensor, support_size: int, epsilon: float = 0.001, step: float = 1.0
) -> torch.Tensor:
    """Categorical logits [..., 2S+1] -> raw scalars [...]: h^-1 of the softmax expectation."""
    bins = torch.arange(-support_size, support_size + 1, dtype=logits.dtype, device=logits.device)
    bins = bins * step
    expectation = (torch.softmax(logits, dim=-1) * bins).sum(-1)
    return inverse_scalar_transform(expectation, epsilon)
