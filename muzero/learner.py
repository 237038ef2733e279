"""The learner: K-step unrolled loss (FIDELITY 4.4-4.8), optimizer, schedule and training step.

Loss per sample, with k = 0..K over the unroll:
    l = sum_k s_k [l^p(pi_{t+k}, p^k) + l^v(z_{t+k}, v^k)] + sum_{k>=1} s_k l^r(u_{t+k}, r^k)
where s_0 = 1 and s_k = 1/K for recurrent steps (pc1), the gradient into each hidden state is
halved at the start of every dynamics step after the first (pc1 `scale_gradient`), and the batch
is reduced by the mean weighted by importance weights (4.11). With SGD and Adam, weight decay is
the optimizer's L2 term on all parameters: SGD's weight_decay=c is the gradient of
c/2 * ||theta||^2, the same as pc1's c * tf.nn.l2_loss (4.5). AdamW decays matrices and kernels
directly by lr * c per step and leaves biases and norm gains alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from muzero.config import TrainingConfig
from muzero.networks import MuZeroNetwork
from muzero.replay.buffer import Batch


class NonFiniteLossError(RuntimeError):
    """The loss became NaN or infinite; training stops instead of corrupting the checkpoint."""


def scale_gradient(x: torch.Tensor, scale: float) -> torch.Tensor:
    """Identity in the forward pass; multiplies the gradient by `scale` in the backward pass."""
    return x * scale + x.detach() * (1.0 - scale)


def policy_cross_entropy(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Cross-entropy [B] of policy logits [B, A] against target distributions [B, A]."""
    return -(target * torch.log_softmax(logits, dim=-1)).sum(-1)


@dataclass
class LossOutput:
    """The scalar loss to minimise and its parts (already reduced over the batch)."""

    total: torch.Tensor
    value: float
    reward: float
    policy: float
    priority: np.ndarray  # [B] |v^0 - z_t|, for refreshing priorities


def _has_batch_norm(module: torch.nn.Module) -> bool:
    return any(isinstance(m, torch.nn.modules.batchnorm._BatchNorm) for m in module.modules())


def unrolled_loss(
    network: MuZeroNetwork, batch: Batch, config: TrainingConfig, device: torch.device | str = "cpu"
) -> LossOutput:
    """The MuZero loss of one batch: initial inference at t, then K recurrent steps."""

    def tensor(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(a, device=device)

    observation = tensor(batch.observation)
    actions = tensor(batch.actions)  # [B, K]
    # Targets and masks are [B, K + 1]; the losses below are computed on [K + 1, B].
    z, u, pi = tensor(batch.target_value).T, tensor(batch.target_reward).T, batch.target_policy
    pi = tensor(pi).transpose(0, 1)  # [K + 1, B, A]
    value_mask, policy_mask = tensor(batch.value_mask).T, tensor(batch.policy_mask).T
    weight = tensor(batch.weight)
    num_unroll = actions.shape[1]

    hidden = network.representation(observation)
    hiddens, reward_logits = [hidden], []
    for k in range(1, num_unroll + 1):
        if k > 1:
            # Halve the gradient entering this dynamics step; step k-1's heads saw it unscaled.
            hidden = scale_gradient(hidden, 0.5)
        hidden, step_reward_logits = network.dynamics(hidden, actions[:, k - 1])
        hiddens.append(hidden)
        reward_logits.append(step_reward_logits)

    # f does not feed the unroll, so it can run once over all K + 1 states: a third of the
    # small-op overhead on tic-tac-toe. Batch norm would then pool its statistics over unroll
    # depths, so a network with batch norm keeps one call per step, as the paper does.
    if _has_batch_norm(network):
        heads = [network.prediction(h) for h in hiddens]
        policy_logits = torch.stack([p for p, _ in heads])
        value_logits = torch.stack([v for _, v in heads])
    else:
        policy_logits, value_logits = network.prediction(torch.stack(hiddens).flatten(0, 1))
        policy_logits = policy_logits.unflatten(0, (num_unroll + 1, -1))  # [K + 1, B, A]
        value_logits = value_logits.unflatten(0, (num_unroll + 1, -1))  # [K + 1, B, V]

    # s_0 = 1 for the initial inference, s_k = 1/K for each recurrent step.
    step_scale = torch.full((num_unroll + 1, 1), 1.0 / max(num_unroll, 1), device=device)
    step_scale[0] = 1.0
    value_loss = (step_scale * value_mask * network.value_head.loss(value_logits, z)).sum(0)
    policy_loss = (step_scale * policy_mask * policy_cross_entropy(policy_logits, pi)).sum(0)
    if num_unroll > 0:  # no reward loss at k = 0 (FIDELITY 4.3)
        step_reward_loss = network.reward_head.loss(torch.stack(reward_logits), u[1:])
        if batch.reward_mask is not None:
            step_reward_loss = step_reward_loss * tensor(batch.reward_mask).T[1:]
        reward_loss = (step_scale[1:] * step_reward_loss).sum(0)
    else:
        reward_loss = torch.zeros_like(value_loss)
    value_0 = network.value_head.to_scalar(value_logits[0].detach())
    priority = (value_0 - z[0]).abs().cpu().numpy()

    def reduce(per_sample: torch.Tensor) -> torch.Tensor:
        return (per_sample * weight).mean()

    v, r, p = reduce(value_loss), reduce(reward_loss), reduce(policy_loss)
    total = (
        config.value_loss_weight * v + config.reward_loss_weight * r + config.policy_loss_weight * p
    )
    return LossOutput(
        total=total,
        value=float(v.detach()),
        reward=float(r.detach()),
        policy=float(p.detach()),
        priority=priority,
    )


def learning_rate(step: int, config: TrainingConfig) -> float:
    """lr_init * decay^(step / decay_steps) (pc1), after an optional linear warm-up."""
    lr = config.learning_rate * config.lr_decay_rate ** (step / config.lr_decay_steps)
    if config.lr_warmup_steps > 0 and step < config.lr_warmup_steps:
        lr *= (step + 1) / config.lr_warmup_steps
    return lr


def decay_groups(network: torch.nn.Module, weight_decay: float) -> list[dict]:
    """Parameter groups for decoupled decay: matrices and kernels decay; biases, norm gains not."""
    params = [p for p in network.parameters() if p.requires_grad]
    decay = [p for p in params if p.ndim >= 2]
    no_decay = [p for p in params if p.ndim < 2]
    return [
        {"params": decay, "weight_decay": weight_decay},
        {"params": no_decay, "weight_decay": 0.0},
    ]


def make_optimizer(network: MuZeroNetwork, config: TrainingConfig) -> torch.optim.Optimizer:
    """SGD with momentum (the paper), Adam with L2 on all parameters, or AdamW."""
    if config.optimizer == "sgd":
        return torch.optim.SGD(
            network.parameters(),
            lr=config.learning_rate,
            momentum=config.momentum,
            weight_decay=config.weight_decay,
            foreach=True,
        )
    if config.optimizer == "adamw":
        optimizer_class, params = torch.optim.AdamW, decay_groups(network, config.weight_decay)
    else:
        optimizer_class, params = torch.optim.Adam, list(network.parameters())
    try:
        # One fused kernel for the whole update: 8-10% more tic-tac-toe training steps per
        # second on CPU than foreach (bench_learner, 2-core machine).
        return optimizer_class(
            params, lr=config.learning_rate, weight_decay=config.weight_decay, fused=True
        )
    except (RuntimeError, TypeError, ValueError):
        # A torch or device without a fused Adam: one batched update over all parameters.
        return optimizer_class(
            params, lr=config.learning_rate, weight_decay=config.weight_decay, foreach=True
        )


class Learner:
    """Owns the network's training state: optimizer, step counter, one `train_step` at a time."""

    def __init__(self, network: MuZeroNetwork, config: TrainingConfig, device: str = "cpu"):
        self.network = network
        self.config = config
        self.device = device
        self.optimizer = make_optimizer(network, config)
        self.step = 0

    def train_step(self, batch: Batch) -> dict[str, float]:
        """One gradient step on `batch`; returns the losses and the learning rate used."""
        self.network.train()
        lr = learning_rate(self.step, self.config)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        loss = unrolled_loss(self.network, batch, self.config, self.device)
        if not math.isfinite(float(loss.total.detach())):
            raise NonFiniteLossError(
                f"non-finite loss at training step {self.step}: value {loss.value}, reward "
                f"{loss.reward}, policy {loss.policy}; try a lower training.learning_rate or "
                "set training.max_grad_norm"
            )
        self.optimizer.zero_grad(set_to_none=True)
        loss.total.backward()
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.network.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.step += 1
        self.last_priority = loss.priority
        return {
            "loss": float(loss.total.detach()),
            "value_loss": loss.value,
            "reward_loss": loss.reward,
            "policy_loss": loss.policy,
            "lr": lr,
        }
