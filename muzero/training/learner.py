"""The learner: K-step unrolled loss (FIDELITY 4.4-4.8), optimizer, schedule and training step.

Loss per sample, with k = 0..K over the unroll:
    l = sum_k s_k [l^p(pi_{t+k}, p^k) + l^v(z_{t+k}, v^k)] + sum_{k>=1} s_k l^r(u_{t+k}, r^k)
(plus, optionally, lambda sum_{k>=1} s_k l^c for EfficientZero's consistency, FIDELITY E1, and
sum_{k>=1} s_k l^d for a termination head's binary cross-entropy, `termination_loss`)
where s_0 = 1 and s_k = 1/K for recurrent steps (the paper's text), or 1/len(actions) per sample
(pc1: the recorded actions in the window, fewer than K near a game's end; FIDELITY 4.6), or a
configured constant; the gradient into each hidden state is halved at the start of every
dynamics step after the first (pc1 `scale_gradient`), and the batch is reduced by the mean
weighted by importance weights (4.11). With SGD and Adam, weight decay is
the optimizer's L2 term on all parameters: SGD's weight_decay=c is the gradient of
c/2 * ||theta||^2, the same as pc1's c * tf.nn.l2_loss (4.5). AdamW decays matrices and kernels
directly by lr * c per step and leaves biases and norm gains alone.

MuZero Reanalyse (FIDELITY 5.1-5.3) runs here too: a batch's value targets can be closed by the
target network (`close_value_targets`), and a share of its samples searched again in one batched
search whose visit distributions replace their policy targets (`reanalyse_targets`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
import torch

from muzero.config import SearchConfig, TrainingConfig
from muzero.networks import MuZeroNetwork
from muzero.networks.inference import NetworkSearch
from muzero.replay.buffer import Batch, ReplayBuffer
from muzero.training.averaging import WeightAverage
from muzero.training.selfplay import smooth_policy_target


class NonFiniteLossError(RuntimeError):
    """The loss became NaN or infinite; training stops instead of corrupting the checkpoint."""


class _ScaleGradient(torch.autograd.Function):
    """The identity whose backward multiplies the gradient by a constant."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, scale: float) -> torch.Tensor:
        ctx.scale = scale
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        return grad * ctx.scale, None


def scale_gradient(x: torch.Tensor, scale: float) -> torch.Tensor:
    """Identity in the forward pass; multiplies the gradient by `scale` in the backward pass
    (pc1's x * s + stop_gradient(x) * (1 - s), as one op each way instead of four)."""
    return _ScaleGradient.apply(x, scale)


def negative_cosine_similarity(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """-cos(x, y) [N] of vectors x, y [N, D] (EfficientZero's consistency loss, FIDELITY E1)."""
    x = torch.nn.functional.normalize(x, dim=-1, eps=1e-5)
    y = torch.nn.functional.normalize(y, dim=-1, eps=1e-5)
    return -(x * y).sum(-1)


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
    consistency: float = 0.0
    termination: float = 0.0


def _has_termination_head(network: MuZeroNetwork) -> bool:
    """Whether the network has a termination head (test doubles may lack the attribute)."""
    return getattr(network, "termination_net", None) is not None


def _has_batch_norm(network: MuZeroNetwork) -> bool:
    """Whether the heads (the policy, value and reward nets, else the whole module) hold batch
    norm; the projector's does not count, as it never sees the heads' stacked call."""
    names = ("policy_net", "value_net", "reward_net")
    nets = [getattr(network, n) for n in names if hasattr(network, n)]
    return any(
        isinstance(m, torch.nn.modules.batchnorm._BatchNorm)
        for net in nets or [network]
        for m in net.modules()
    )


def consistency_loss(
    network: MuZeroNetwork,
    unrolled: torch.Tensor,
    next_observation: torch.Tensor,
    mask: torch.Tensor,
) -> torch.Tensor:
    """EfficientZero's temporal consistency [K, B] (FIDELITY E1): -cos between the predictor on
    the projected unrolled states `unrolled` [K, B, *latent] and the projection of h on the real
    observations `next_observation` [B, K, *obs], whose branch has no gradient (SimSiam).

    Each unroll step is projected as a batch of its own, as EZ's per-step calls do, so that the
    projector's batch norms (and h's on the target branch) normalise each depth by its own
    statistics. Only the real states, `mask` [K, B] = 1, enter them: batch norm would otherwise
    pool the padding past episode ends into every sample's statistics. The rest are 0.
    """
    num_unroll, batch = unrolled.shape[:2]
    real = mask > 0
    counts = real.sum(1).tolist()  # one host sync for all K steps
    steps = []
    for k in range(num_unroll):
        loss = torch.zeros(batch, device=unrolled.device)
        if counts[k] >= 2:  # batch norm needs two samples
            rows = real[k]
            with torch.no_grad():
                observed = network.representation(next_observation[:, k][rows])
                target = network.project(observed, online=False)
            online = network.project(unrolled[k][rows], online=True)
            loss = loss.masked_scatter(rows, negative_cosine_similarity(online, target))
        steps.append(loss)
    return torch.stack(steps)


def termination_loss(
    network: MuZeroNetwork,
    unrolled: torch.Tensor,
    batch: Batch,
    config: TrainingConfig,
    device: torch.device | str = "cpu",
) -> torch.Tensor:
    """The termination head's loss [K, B] on g's states `unrolled` [K, B, *latent]: binary
    cross-entropy against batch.terminal at the real steps and the step that ended the game.

    Steps that end the game weigh `termination_pos_weight` w. The loss sees the head's logit
    plus log w. A w-weighted cross-entropy is minimised where that logit is log(w P / (1 - P)),
    P = P(end), so the head's own logit converges to log(P / (1 - P)), the calibrated
    probability the search needs, while each batch's few deaths pull as hard as w times as many.
    On a residual tower the head's batch norm sees all K steps at once (pooled statistics).
    """
    if batch.terminal is None:
        raise ValueError("network.termination_head needs batches with `terminal` targets")
    target = torch.as_tensor(batch.terminal, device=device).T[1:]  # [K, B]
    mask = torch.maximum(torch.as_tensor(batch.policy_mask, device=device).T[1:], target)
    logits = network.termination(unrolled.flatten(0, 1)).view_as(target)
    pos_weight = config.termination_pos_weight
    loss = torch.nn.functional.binary_cross_entropy_with_logits(
        logits + math.log(pos_weight),
        target,
        pos_weight=torch.tensor(pos_weight, device=device),
        reduction="none",
    )
    return loss * mask


def value_prefix_targets(
    reward: torch.Tensor, mask: torch.Tensor | None, horizon: int
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """EfficientZero's value-prefix targets (FIDELITY E2) from step rewards u_{t+1..t+K} [K, B]:
    at step k the undiscounted sum of u since the LSTM's last reset, which comes before k = 1 and
    after every `horizon` steps, so k = 1..H sums u_{t+1..t+k}, k = H+1 starts again. `mask`
    [K, B] (0 where u is unknown, past a record's cut) masks every prefix that includes such a u.
    """
    num_unroll, batch = reward.shape
    pad = -num_unroll % horizon
    # [segments, H, B]: one row per horizon, summed along it.
    segments = torch.nn.functional.pad(reward, (0, 0, 0, pad)).view(-1, horizon, batch)
    prefix = segments.cumsum(1).view(-1, batch)[:num_unroll]
    if mask is None:
        return prefix, None
    known = torch.nn.functional.pad(mask, (0, 0, 0, pad), value=1.0).view(-1, horizon, batch)
    return prefix, known.cumprod(1).view(-1, batch)[:num_unroll]


def recurrent_step_scale(
    policy_mask: np.ndarray, num_unroll: int, config: TrainingConfig
) -> torch.Tensor:
    """s_k [K + 1, B] (or [K + 1, 1] where it is the same for every sample): 1 at k = 0, then
    `training.recurrent_loss_scale`, else 1/K, or 1/len(actions) under
    `recurrent_loss_divisor = "actions"` (FIDELITY 4.6).

    len(actions) is pc1's: the recorded actions a_t..a_{t+K-1} of the window, min(K, T - t).
    The state at t + k is real exactly where the action taken there is recorded, so it is
    the sum of `policy_mask` [B, K + 1] over k < K.
    """
    if config.recurrent_loss_scale > 0 or config.recurrent_loss_divisor == "unroll_steps":
        scale = config.recurrent_loss_scale or 1.0 / max(num_unroll, 1)
        step_scale = torch.full((num_unroll + 1, 1), scale)
    else:
        actions = np.asarray(policy_mask, np.float32)[:, :num_unroll].sum(1)
        per_sample = torch.as_tensor(1.0 / np.maximum(actions, 1.0), dtype=torch.float32)
        step_scale = per_sample[None, :].repeat(num_unroll + 1, 1)
    step_scale[0] = 1.0
    return step_scale


class UnrollTensors(NamedTuple):
    """A batch's inputs and targets as tensors, step-major: what `muzero_losses` reads."""

    observation: torch.Tensor  # [B, *obs_shape]
    actions: torch.Tensor  # [B, K] int64
    value: torch.Tensor  # [K + 1, B] z_{t+k}
    reward: torch.Tensor  # [K + 1, B] u_{t+k} (row 0 unused)
    policy: torch.Tensor  # [K + 1, B, A] pi_{t+k}
    value_mask: torch.Tensor  # [K + 1, B]
    policy_mask: torch.Tensor  # [K + 1, B]
    reward_mask: torch.Tensor | None  # [K + 1, B], or None: every reward is known
    step_scale: torch.Tensor  # [K + 1, B] or [K + 1, 1] s_k


def unroll_tensors(
    batch: Batch, config: TrainingConfig, device: torch.device | str = "cpu"
) -> UnrollTensors:
    """`batch`'s arrays as the tensors of `UnrollTensors` (no copy where dtype and device fit)."""

    def tensor(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(a, device=device)

    actions = tensor(batch.actions)
    return UnrollTensors(
        observation=tensor(batch.observation),
        actions=actions,
        value=tensor(batch.target_value).T,
        reward=tensor(batch.target_reward).T,
        policy=tensor(batch.target_policy).transpose(0, 1),
        value_mask=tensor(batch.value_mask).T,
        policy_mask=tensor(batch.policy_mask).T,
        reward_mask=None if batch.reward_mask is None else tensor(batch.reward_mask).T,
        step_scale=recurrent_step_scale(batch.policy_mask, actions.shape[1], config).to(device),
    )


def muzero_losses(
    network: MuZeroNetwork, t: UnrollTensors
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The unroll and its three losses: tensors in, tensors out (no numpy, no host sync).

    Returns the per-sample value, reward and policy losses [B] (each summed over k with s_k),
    the states s^0..s^K [K + 1, B, *latent] and the value logits at k = 0 [B, V].
    A value-prefix network (FIDELITY E2) trains its prefix against `value_prefix_targets`.
    """
    num_unroll = t.actions.shape[1]
    # The heads (f, and g's reward) do not feed the unroll, so they can run once over all
    # states: fewer, larger ops. Batch norm would then pool its statistics over unroll depths,
    # so a network with batch norm keeps one call per step, as the paper does.
    per_step = _has_batch_norm(network)
    horizon = getattr(network, "value_prefix_horizon", 0)
    hidden = network.representation(t.observation)
    hiddens, reward_logits = [hidden], []
    for k in range(1, num_unroll + 1):
        if k > 1:
            # Halve the gradient entering this dynamics step; step k-1's heads saw it unscaled.
            hidden = scale_gradient(hidden, 0.5)
        if per_step and not horizon:
            hidden, step_reward_logits = network.dynamics(hidden, t.actions[:, k - 1])
            reward_logits.append(step_reward_logits)
        else:
            hidden = network.next_state(hidden, t.actions[:, k - 1])
        hiddens.append(hidden)
    states = torch.stack(hiddens)  # [K + 1, B, *latent]

    if per_step:
        heads = [network.prediction(h) for h in hiddens]
        policy_logits = torch.stack([p for p, _ in heads])
        value_logits = torch.stack([v for _, v in heads])
        reward_logits = torch.stack(reward_logits) if reward_logits else None
    else:
        policy_logits, value_logits = network.prediction(states.flatten(0, 1))
        policy_logits = policy_logits.unflatten(0, (num_unroll + 1, -1))  # [K + 1, B, A]
        value_logits = value_logits.unflatten(0, (num_unroll + 1, -1))  # [K + 1, B, V]
        if num_unroll > 0 and not horizon:
            reward_logits = network.reward(states[1:].flatten(0, 1))
            reward_logits = reward_logits.unflatten(0, (num_unroll, -1))  # [K, B, R]
    if num_unroll > 0 and horizon:
        reward_logits = network.value_prefix_unroll(states[1:], per_step)  # [K, B, R]

    step_scale = t.step_scale
    value_loss = (step_scale * t.value_mask * network.value_head.loss(value_logits, t.value)).sum(0)
    policy_loss = policy_cross_entropy(policy_logits, t.policy)
    policy_loss = (step_scale * t.policy_mask * policy_loss).sum(0)
    if num_unroll > 0:  # no reward loss at k = 0 (FIDELITY 4.3)
        reward = t.reward[1:]
        reward_mask = None if t.reward_mask is None else t.reward_mask[1:]
        if horizon:
            reward, reward_mask = value_prefix_targets(reward, reward_mask, horizon)
        step_reward_loss = network.reward_head.loss(reward_logits, reward)
        if reward_mask is not None:
            step_reward_loss = step_reward_loss * reward_mask
        reward_loss = (step_scale[1:] * step_reward_loss).sum(0)
    else:
        reward_loss = torch.zeros_like(value_loss)
    return value_loss, reward_loss, policy_loss, states, value_logits[0]


def unrolled_loss(
    network: MuZeroNetwork,
    batch: Batch,
    config: TrainingConfig,
    device: torch.device | str = "cpu",
) -> LossOutput:
    """The MuZero loss of one batch: initial inference at t, then K recurrent steps; the
    optional consistency and termination terms run on the states `muzero_losses` returns."""
    t = unroll_tensors(batch, config, device)
    value_loss, reward_loss, policy_loss, states, value_logits_0 = muzero_losses(network, t)
    num_unroll = t.actions.shape[1]
    step_scale, policy_mask = t.step_scale, t.policy_mask
    weight = torch.as_tensor(batch.weight, device=device)

    def tensor(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(a, device=device)

    if config.consistency_loss_weight > 0 and num_unroll > 0:
        if batch.next_observation is None:
            raise ValueError(
                "training.consistency_loss_weight > 0 needs batches with next_observation: "
                "sample them with buffer.sample(..., next_observations=True)"
            )
        # Only real states t+k have an observation to compare with.
        per_step = consistency_loss(
            network, states[1:], tensor(batch.next_observation), policy_mask[1:]
        )
        consistency = (step_scale[1:] * per_step).sum(0)
    else:
        consistency = torch.zeros_like(value_loss)
    if _has_termination_head(network) and num_unroll > 0:
        per_step = termination_loss(network, states[1:], batch, config, device)
        termination = (step_scale[1:] * per_step).sum(0)
    else:
        termination = torch.zeros_like(value_loss)
    value_0 = network.value_head.to_scalar(value_logits_0.detach())
    priority = (value_0 - t.value[0]).abs().cpu().numpy()

    def reduce(per_sample: torch.Tensor) -> torch.Tensor:
        return (per_sample * weight).mean()

    v, r, p = reduce(value_loss), reduce(reward_loss), reduce(policy_loss)
    c, d = reduce(consistency), reduce(termination)
    total = (
        config.value_loss_weight * v
        + config.reward_loss_weight * r
        + config.policy_loss_weight * p
        + config.consistency_loss_weight * c
        + config.termination_loss_weight * d
    )
    return LossOutput(
        total=total,
        value=float(v.detach()),
        reward=float(r.detach()),
        policy=float(p.detach()),
        priority=priority,
        consistency=float(c.detach()),
        termination=float(d.detach()),
    )


def sample_batch(
    buffer: ReplayBuffer, config: TrainingConfig, rng: np.random.Generator, step: int = 0
) -> Batch:
    """A batch of `config.batch_size` K-step windows with what the configured losses need, for
    the learner at training step `step`."""
    return buffer.sample(
        config.batch_size,
        config.num_unroll_steps,
        rng,
        next_observations=config.consistency_loss_weight > 0,
        bootstrap_observations=buffer.config.value_bootstrap in ("target", "reanalyse"),
        step=step,
        reanalyse_fraction=buffer.config.reanalyse_fraction,
    )


@torch.no_grad()
def close_value_targets(
    network: MuZeroNetwork, batch: Batch, device: torch.device | str = "cpu"
) -> Batch:
    """`batch` with z_{t+k} = reward sum + d^n v(h(o_{t+k+n})) [B, K+1] from `network`'s f
    (the target network of MuZero Reanalyse, FIDELITY 5.2); windows without a bootstrap keep
    their reward sum."""
    if batch.bootstrap_observation is None:
        raise ValueError(
            "the batch has no bootstrap observations: sample it with "
            "buffer.sample(..., bootstrap_observations=True)"
        )
    discount = batch.bootstrap_discount  # [B, K+1]
    # Only windows that bootstrap need the network; in two-player games (-gamma)^n < 0 for odd n.
    need = np.flatnonzero(discount != 0)
    values = np.zeros(discount.size, np.float32)
    if need.size:
        observation = batch.bootstrap_observation.reshape(-1, *batch.observation.shape[1:])
        network.eval()
        out = network.initial_inference(torch.as_tensor(observation[need], device=device))
        values[need] = out.value.float().cpu().numpy()
    z = batch.value_reward_sum + discount * values.reshape(discount.shape)
    return dataclasses.replace(batch, target_value=z.astype(np.float32))


@torch.no_grad()
def reanalyse_targets(
    search: NetworkSearch,
    batch: Batch,
    rng: np.random.Generator,
    add_noise: bool = True,
    policy_target_smoothing: float = 0.0,
) -> tuple[Batch, int]:
    """`batch` with fresh policy targets for its reanalysed samples (FIDELITY 5.1), and the
    number of positions searched.

    One batched search runs from every real unroll position t+k [N, K+1] of the samples in
    `batch.reanalyse_index`; its policy targets (smoothed as the actors smooth theirs) replace
    pi_{t+k} there, and positions past a game's end keep their absorbing targets. Where the batch
    carries `reanalyse_bootstrap_legal` (`replay.value_bootstrap = "reanalyse"`), the same search
    also runs from each bootstrap position, and z_{t+k} = reward sum + d^n * its root value.
    """
    rows = batch.reanalyse_index
    if rows is None or rows.size == 0:
        return batch, 0
    if batch.reanalyse_observation is None or batch.reanalyse_legal is None:
        raise ValueError("reanalyse rows need their observations and legal actions")
    inside = batch.policy_mask[rows] > 0  # [N, K+1]
    legal = batch.reanalyse_legal[inside]  # [M, A]
    roots, root_legal = [batch.reanalyse_observation[inside]], [legal]
    closes = None
    if batch.reanalyse_bootstrap_legal is not None:
        assert batch.bootstrap_observation is not None and batch.bootstrap_discount is not None
        closes = batch.bootstrap_discount[rows] != 0  # [N, K+1]
        roots.append(batch.bootstrap_observation[rows][closes])
        root_legal.append(batch.reanalyse_bootstrap_legal[closes])
    result = search.run(np.concatenate(roots), np.concatenate(root_legal), rng, add_noise=add_noise)
    num_policy = len(legal)
    policy = batch.target_policy.copy()
    rows_policy = policy[rows]
    rows_policy[inside] = smooth_policy_target(
        result.policy_target[:num_policy], legal, policy_target_smoothing
    )
    policy[rows] = rows_policy
    value = batch.target_value
    if closes is not None:
        assert batch.value_reward_sum is not None and batch.bootstrap_discount is not None
        value = value.copy()
        rows_value = value[rows]
        reward_sum, discount = batch.value_reward_sum[rows], batch.bootstrap_discount[rows]
        rows_value[closes] = reward_sum[closes] + discount[closes] * result.root_value[num_policy:]
        value[rows] = rows_value
    searched = len(result.root_value)
    return dataclasses.replace(batch, target_policy=policy, target_value=value), searched


@dataclass
class Reanalyse:
    """How the learner searches its reanalysed samples: the actors' search and settings, with
    the target network theta^- or the current weights (`replay.reanalyse_network`)."""

    search: SearchConfig
    discount: float
    two_player: bool
    network: Literal["target", "current"] = "target"
    add_noise: bool = True
    policy_target_smoothing: float = 0.0
    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False)
    _searcher: NetworkSearch | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        # A stream of its own, apart from the trainer's default_rng(seed) that samples batches.
        self.rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(1,)))

    def searcher(self, network: MuZeroNetwork, device: torch.device | str) -> NetworkSearch:
        """The batched search over `network` (its folded copy follows the network's weights)."""
        if self._searcher is None:
            self._searcher = NetworkSearch(
                network, self.search, self.discount, self.two_player, str(device)
            )
        self._searcher.network = network
        return self._searcher


def learning_rate(step: int, config: TrainingConfig) -> float:
    """lr_init * decay^(step / decay_steps) (pc1), or under `lr_schedule = "cosine"` lr_init *
    (1 + cos(pi * step / training_steps)) / 2, held at 0 past the last step (MuZero Unplugged,
    FIDELITY 5.4); either after an optional linear warm-up."""
    if config.lr_schedule == "cosine":
        progress = min(step / max(config.training_steps, 1), 1.0)
        lr = config.learning_rate * 0.5 * (1.0 + math.cos(math.pi * progress))
    else:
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

    def __init__(
        self,
        network: MuZeroNetwork,
        config: TrainingConfig,
        device: str = "cpu",
        reanalyse: Reanalyse | None = None,
    ):
        self.network = network
        self.config = config
        self.device = device
        self.reanalyse = reanalyse
        self.optimizer = make_optimizer(network, config)
        self.step = 0
        # theta^-, made on the first batch that needs it and refreshed every
        # `target_update_interval` steps from then on.
        self.target_network: MuZeroNetwork | None = None
        self._target_step = 0
        # The weights that evaluation plays with, where `training.ema_decay` asks for them.
        self.average = WeightAverage(network, config.ema_decay) if config.ema_decay > 0 else None

    def _target(self) -> MuZeroNetwork:
        """The target network, refreshed from the network when it is due."""
        if self.target_network is None:
            self.target_network = copy.deepcopy(self.network)
            self._target_step = self.step
        elif self.step - self._target_step >= self.config.target_update_interval:
            self.target_network.load_state_dict(self.network.state_dict())
            self._target_step = self.step
        return self.target_network

    def target_state(self) -> dict | None:
        """theta^- and the step of its last refresh, for a checkpoint; None before it exists."""
        if self.target_network is None:
            return None
        return {"model": self.target_network.state_dict(), "step": self._target_step}

    def load_target_state(self, state: dict) -> None:
        """Restore theta^- as `target_state` saved it, so a resumed run keeps its refresh cycle."""
        self.target_network = copy.deepcopy(self.network)
        self.target_network.load_state_dict(state["model"])
        self._target_step = int(state["step"])

    def train_step(self, batch: Batch) -> dict[str, float]:
        """One gradient step on `batch`; returns the losses and the learning rate used.

        A batch with bootstrap observations gets its value targets closed by the target
        network first (`replay.value_bootstrap = "target"`), and one with reanalyse rows their
        fresh targets from a search (`replay.reanalyse_fraction`)."""
        if batch.bootstrap_observation is not None:
            batch = close_value_targets(self._target(), batch, self.device)
        reanalysed = {}
        if batch.reanalyse_index is not None:
            batch, reanalysed = self._reanalyse(batch)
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
        if self.average is not None:
            self.average.update(self.network)
        self.step += 1
        self.last_priority = loss.priority
        return {
            "loss": float(loss.total.detach()),
            "value_loss": loss.value,
            "reward_loss": loss.reward,
            "policy_loss": loss.policy,
            **(
                {"consistency_loss": loss.consistency}
                if self.config.consistency_loss_weight
                else {}
            ),
            **(
                {"termination_loss": loss.termination}
                if _has_termination_head(self.network)
                else {}
            ),
            **reanalysed,
            "lr": lr,
        }

    def _reanalyse(self, batch: Batch) -> tuple[Batch, dict[str, float]]:
        """`batch` with its reanalysed targets, and the search's positions and their rate."""
        if self.reanalyse is None:
            raise ValueError(
                "the batch has samples to reanalyse, but the learner has no search for them: "
                "make it with Learner(..., reanalyse=Reanalyse(...))"
            )
        r = self.reanalyse
        network = self._target() if r.network == "target" else self.network
        start = time.perf_counter()
        batch, positions = reanalyse_targets(
            r.searcher(network, self.device), batch, r.rng, r.add_noise, r.policy_target_smoothing
        )
        seconds = time.perf_counter() - start
        return batch, {
            "reanalyse_positions": float(positions),
            "reanalyse_positions_per_s": positions / seconds if positions else 0.0,
        }
