"""MuZeroNetwork: representation h, dynamics g and prediction f behind two inference calls.

- `initial_inference(obs)`   = h then f: s0 = h(o), (p0, v0) = f(s0).
- `recurrent_inference(s, a)` = g then f: (s', r) = g(s, a), (p, v) = f(s').

Hidden states are min-max scaled to [0, 1] per sample after h and after every g step (App. G),
the same range as the action planes they are concatenated with. Under `network.value_prefix`
g's reward head is EfficientZero's value prefix, an LSTM stepped along the unroll
(`ValuePrefixHead`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from muzero.config import NetworkConfig
from muzero.networks.heads import ScalarHead


class NetworkOutput(NamedTuple):
    """One inference step over a batch of B states."""

    hidden: torch.Tensor  # [B, *latent_shape]
    value: torch.Tensor  # [B] scalar value, from the side to move
    reward: torch.Tensor  # [B] scalar reward of the step into this state (0 at the root)
    policy_logits: torch.Tensor  # [B, A]
    value_logits: torch.Tensor  # [B, value_head.size]
    reward_logits: torch.Tensor  # [B, reward_head.size] (zeros at the root)
    # [B] 1 - P(the step into this state ended the episode), from the termination head; None
    # without one (and at the root)
    continuation: torch.Tensor | None = None
    # A value-prefix network's LSTM state (h, c), each [B, lstm_hidden_size], after this step
    # (zeros at the root); None otherwise
    lstm_state: tuple[torch.Tensor, torch.Tensor] | None = None


def scale_hidden_state(s: torch.Tensor) -> torch.Tensor:
    """Min-max scale each sample of s [B, ...] to [0, 1] over all its elements."""
    flat = s.flatten(1)
    lo, hi = torch.aminmax(flat, dim=1, keepdim=True)
    return ((flat - lo) / (hi - lo).clamp_min(1e-5)).view_as(s)


def zero_last_linear(module: nn.Module) -> None:
    """Zero the weights and bias of the last nn.Linear in `module`.

    A categorical head reads out h^-1 of the mean over a support of +-S bins, so small random
    logits already mean values of +-10 to +-80 (MinAtar's untrained nets, rewards of 0 or 1);
    uniform logits read out 0. EfficientZero zero-initialises these layers (FIDELITY E4).
    """
    last = [m for m in module.modules() if isinstance(m, nn.Linear)][-1]
    nn.init.zeros_(last.weight)
    nn.init.zeros_(last.bias)


def _mlp(sizes: list[int], activate_last: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2 or activate_last:
            layers += [nn.LayerNorm(n_out), nn.ReLU()]
    return nn.Sequential(*layers)


class ResidualBlock(nn.Module):
    """Two 3x3 convs with batch norm and a skip connection (AlphaZero tower block)."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = nn.Conv2d(channels, channels, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [B, C, H, W] -> [B, C, H, W]."""
        y = torch.relu(self.bn1(self.conv1(x)))
        return torch.relu(x + self.bn2(self.conv2(y)))


def _tower(in_channels: int, channels: int, num_blocks: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(in_channels, channels, 3, padding=1, bias=False),
        nn.BatchNorm2d(channels),
        nn.ReLU(),
        *[ResidualBlock(channels) for _ in range(num_blocks)],
    )


class _ConvHead(nn.Module):
    """AlphaZero-style head: a 1x1 conv that cuts the planes, then fully connected layers."""

    def __init__(self, channels: int, head_channels: int, area: int, hidden: int, out: int):
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(channels, head_channels, 1, bias=False),
            nn.BatchNorm2d(head_channels),
            nn.ReLU(),
        )
        self.fc = _mlp([head_channels * area, hidden, out])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [B, C, H, W] -> [B, out]."""
        return self.fc(self.conv(x).flatten(1))


class AtariDownsample(nn.Module):
    """The paper's Atari front of h (FIDELITY 1.6): 96x96 -> 48 -> 24 -> 12 -> 6, 3x3 kernels.

    conv stride 2 (c1 planes), n1 res blocks; conv stride 2 (c2), n2 blocks; avg-pool stride 2,
    n3 blocks; avg-pool stride 2.
    """

    def __init__(self, in_channels: int, c1: int, c2: int, blocks: tuple[int, int, int]):
        super().__init__()
        n1, n2, n3 = blocks
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, c1, 3, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(c1),
            nn.ReLU(),
            *[ResidualBlock(c1) for _ in range(n1)],
            nn.Conv2d(c1, c2, 3, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(c2),
            nn.ReLU(),
            *[ResidualBlock(c2) for _ in range(n2)],
            nn.AvgPool2d(3, stride=2, padding=1),
            *[ResidualBlock(c2) for _ in range(n3)],
            nn.AvgPool2d(3, stride=2, padding=1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [B, C, H, W] -> [B, c2, ceil(H/16), ceil(W/16)] (6x6 from 96x96)."""
        return self.net(x)


LSTMState = tuple[torch.Tensor, torch.Tensor]


class ValuePrefixHead(nn.Module):
    """EfficientZero's value prefix (FIDELITY E2): g's state, cut down to a vector, steps an
    LSTM whose output (normalised, ReLU) an MLP reads out as reward logits. What it predicts is
    the reward summed over the steps since the LSTM's state was last zero.

    `reduce` maps next hidden states [B, *latent] to vectors [B, F] (a residual tower's 1x1 conv
    head, or nothing on a latent vector); `norm` is EZ's batch norm on the LSTM output (a
    layer norm beside MLP backbones, which hold no batch norm).
    """

    def __init__(
        self, reduce: nn.Module, features: int, lstm_size: int, norm: nn.Module, out: nn.Module
    ):
        super().__init__()
        self.reduce = reduce
        self.lstm = nn.LSTM(features, lstm_size)
        self.norm = norm
        self.fc = out
        self.lstm_size = lstm_size

    def zero_state(self, batch: int, like: torch.Tensor) -> LSTMState:
        """The reset state (h, c), each [B, lstm_size] of `like`'s dtype and device."""
        zeros = like.new_zeros(batch, self.lstm_size)
        return zeros, zeros

    def read_out(self, output: torch.Tensor) -> torch.Tensor:
        """LSTM outputs [N, lstm_size] -> reward logits [N, R]."""
        return self.fc(torch.relu(self.norm(output)))

    def forward(
        self, next_hidden: torch.Tensor, state: LSTMState | None = None
    ) -> tuple[torch.Tensor, LSTMState]:
        """One step from `state` (None: the reset state): next hidden [B, *latent] -> (prefix
        logits [B, R], the new state (h, c) [B, lstm_size] each)."""
        x = self.reduce(next_hidden)
        if state is None:
            state = self.zero_state(len(x), x)
        output, (h, c) = self.lstm(x[None], (state[0][None], state[1][None]))
        return self.read_out(output[0]), (h[0], c[0])

    def unroll(self, states: torch.Tensor, horizon: int, per_step: bool) -> torch.Tensor:
        """Prefix logits [K, B, R] along unrolled states [K, B, *latent], the LSTM starting from
        zero at k = 1 and again after every `horizon` steps (k = horizon + 1, 2 horizon + 1, ...).

        `per_step` calls the reduction and the read-out once per step, so that their batch norms
        see each unroll depth alone, as EZ's per-step calls do; otherwise they run once over all
        K steps and the LSTM once per horizon, the same function in eval mode.
        """
        num_unroll = states.shape[0]
        if per_step:
            logits, state = [], None
            for k in range(num_unroll):
                step_logits, state = self(states[k], None if k % horizon == 0 else state)
                logits.append(step_logits)
            return torch.stack(logits)
        x = self.reduce(states.flatten(0, 1)).unflatten(0, (num_unroll, -1))  # [K, B, F]
        # Each horizon's steps are one LSTM sequence from the zero state.
        outputs = [self.lstm(x[k : k + horizon])[0] for k in range(0, num_unroll, horizon)]
        output = torch.cat(outputs)  # [K, B, lstm_size]
        return self.read_out(output.flatten(0, 1)).unflatten(0, (num_unroll, -1))


class MuZeroNetwork(nn.Module):
    """h, g and f for one game; the backbone is an MLP (vectors), a residual tower (planes) or
    the paper's Atari downsampling followed by a residual tower.

    `input_scale` [C] multiplies the observation's channels first (1/255 for uint8 frames, 1/A
    for action planes: see `muzero.networks.stacking`); None leaves observations as they are.
    `action_planes` [A, P, H, W] is how a board game draws each action at board resolution
    (`network.action_encoding`); without it g sees one tiled one-hot plane per action.
    """

    def __init__(
        self,
        observation_shape: tuple[int, ...],
        num_actions: int,
        config: NetworkConfig,
        input_scale=None,
        action_planes=None,
    ):
        super().__init__()
        self.observation_shape = tuple(observation_shape)
        self.num_actions = num_actions
        self.config = config
        scale = None if input_scale is None else torch.as_tensor(input_scale, dtype=torch.float32)
        # Not persistent: it follows from the config, and older checkpoints lack it.
        self.register_buffer("input_scale", scale, persistent=False)
        self.value_head = ScalarHead(
            config.value_head, config.support_size, config.transform_epsilon, config.support_step
        )
        self.reward_head = ScalarHead(
            config.reward_head, config.support_size, config.transform_epsilon, config.support_step
        )
        backbone = config.backbone
        if backbone == "auto":
            backbone = "resnet" if len(self.observation_shape) == 3 else "mlp"
        if backbone in ("resnet", "atari", "conv") and len(self.observation_shape) != 3:
            raise ValueError(
                f"network.backbone = {backbone!r} needs [C, H, W] observations, "
                f"got {observation_shape}"
            )
        self.backbone = backbone
        self.dyn_out = None  # g's per-action output layer (network.dynamics_output)
        planes = self._action_planes(action_planes)
        # Not persistent either: the game draws them, so a checkpoint needs only the config.
        self.register_buffer("action_planes", planes, persistent=False)
        self.num_action_planes = num_actions if planes is None else planes.shape[1]
        if backbone == "mlp":
            self._build_mlp(config)
        elif backbone == "conv":
            self._build_conv(config)
        elif backbone == "resnet":
            self._build_resnet(config)
        else:
            self._build_atari(config)
        self.value_prefix_horizon = 0  # the LSTM's reset period; 0: per-step rewards
        if config.value_prefix:
            self._build_value_prefix(config)
        for net, head in ((self.value_net, self.value_head), (self.reward_net, self.reward_head)):
            if head.kind == "categorical":
                zero_last_linear(net)
        self.termination_net = None
        if config.termination_head:
            self._build_termination(config)
        self.projector = self.projection_predictor = None
        if config.projection_size > 0:
            self._build_projection(config)

    # -- construction --

    def _action_planes(self, action_planes) -> torch.Tensor | None:
        """The game's action planes [A, P, H, W] as g will use them, or None for one-hot."""
        encoding = self.config.action_encoding
        if encoding == "onehot" or self.backbone != "resnet":
            if encoding == "board":
                raise ValueError(
                    f"network.action_encoding = 'board' needs network.backbone = 'resnet' "
                    f"(got {self.backbone!r}): other backbones take the action as a vector"
                )
            return None
        if action_planes is None:
            if encoding == "board":
                raise ValueError(
                    "network.action_encoding = 'board': this game draws no action planes; "
                    "use 'onehot' (or 'auto')"
                )
            return None
        planes = torch.as_tensor(np.asarray(action_planes), dtype=torch.float32)
        want = (self.num_actions, *self.observation_shape[1:])
        if planes.dim() != 4 or (planes.shape[0], *planes.shape[2:]) != want:
            raise ValueError(
                f"action planes of shape {tuple(planes.shape)} do not fit {self.num_actions} "
                f"actions on a {self.observation_shape[1:]} board: want [A, P, H, W]"
            )
        return planes

    def _build_mlp(self, c: NetworkConfig) -> None:
        n_obs = math.prod(self.observation_shape)
        width = [c.hidden_size] * c.num_layers
        self.latent_shape: tuple[int, ...] = (c.hidden_size,)
        self.repr_net = _mlp([n_obs, *width, c.hidden_size])
        if c.dynamics_output == "per_action":
            # All A outputs in one matmul [B, W] @ [W, A * latent], then the action's slice:
            # cheaper on a CPU than gathering B weight matrices.
            self.dyn_net = _mlp([c.hidden_size + self.num_actions, *width], activate_last=True)
            self.dyn_out = nn.Linear(width[-1], self.num_actions * c.hidden_size)
        else:
            self.dyn_net = _mlp([c.hidden_size + self.num_actions, *width, c.hidden_size])
        self.reward_net = _mlp([c.hidden_size, c.hidden_size, self.reward_head.size])
        self.policy_net = _mlp([c.hidden_size, *width, self.num_actions])
        self.value_net = _mlp([c.hidden_size, *width, self.value_head.size])

    def _build_conv(self, c: NetworkConfig) -> None:
        # MinAtar's DQN torso (Young & Tian 2019: one 3x3 conv of 16 planes, then fully
        # connected) as h; g and f are the MLPs on the latent vector. ~5x cheaper on a CPU than
        # a residual tower at 10x10.
        in_channels, height, width = self.observation_shape
        self._build_mlp(c)
        self.repr_net = nn.Sequential(
            nn.Conv2d(in_channels, c.channels, 3, padding=1),
            nn.ReLU(),
            nn.Flatten(),
            _mlp([c.channels * height * width, c.hidden_size, c.hidden_size]),
        )

    def _build_atari(self, c: NetworkConfig) -> None:
        in_channels, height, width = self.observation_shape
        down = AtariDownsample(in_channels, c.downsample_channels, c.channels, c.downsample_blocks)
        with torch.no_grad():
            _, _, h, w = down(torch.zeros(1, in_channels, height, width)).shape
        self._build_resnet(c, (h, w))
        # h = downsampling, then the tower (16 blocks in the paper) at 6x6.
        self.repr_net = nn.Sequential(
            down, *[ResidualBlock(c.channels) for _ in range(c.num_blocks)]
        )

    def _build_resnet(self, c: NetworkConfig, latent_hw: tuple[int, int] | None = None) -> None:
        in_channels, height, width = self.observation_shape
        if c.dynamics_output != "shared":
            raise ValueError(
                f"network.dynamics_output = {c.dynamics_output!r} needs an MLP dynamics "
                f"(network.backbone 'mlp' or 'conv'), got {self.backbone!r}"
            )
        if latent_hw is not None:
            height, width = latent_hw
        area = height * width
        self.latent_shape = (c.channels, height, width)
        self.repr_net = _tower(in_channels, c.channels, c.num_blocks)
        # The action enters g as planes at board resolution (App. E): the game's drawing of it,
        # or one-hot planes tiled over the board.
        self.dyn_net = _tower(c.channels + self.num_action_planes, c.channels, c.num_blocks)
        self.reward_net = _ConvHead(
            c.channels, c.head_channels, area, c.hidden_size, self.reward_head.size
        )
        self.policy_net = _ConvHead(
            c.channels, c.head_channels, area, c.hidden_size, self.num_actions
        )
        self.value_net = _ConvHead(
            c.channels, c.head_channels, area, c.hidden_size, self.value_head.size
        )

    def _build_value_prefix(self, c: NetworkConfig) -> None:
        # g's reward head becomes the value prefix's (FIDELITY E2): EZ cuts a residual state
        # down with a 1x1 conv, steps the LSTM, then batch norm, ReLU and an MLP.
        size = c.lstm_hidden_size
        out = _mlp([size, c.hidden_size, self.reward_head.size])
        if self.backbone in ("mlp", "conv"):
            reduce, features, norm = nn.Identity(), c.hidden_size, nn.LayerNorm(size)
        else:
            height, width = self.latent_shape[1:]
            reduce = nn.Sequential(
                nn.Conv2d(c.channels, c.head_channels, 1, bias=False),
                nn.BatchNorm2d(c.head_channels),
                nn.ReLU(),
                nn.Flatten(),
            )
            features, norm = c.head_channels * height * width, nn.BatchNorm1d(size)
        self.reward_net = ValuePrefixHead(reduce, features, size, norm, out)
        self.value_prefix_horizon = c.lstm_horizon_len

    def _build_termination(self, c: NetworkConfig) -> None:
        if self.backbone in ("mlp", "conv"):
            self.termination_net = _mlp([c.hidden_size, c.hidden_size, 1])
        else:
            height, width = self.latent_shape[1:]
            self.termination_net = _ConvHead(
                c.channels, c.head_channels, height * width, c.hidden_size, 1
            )
        # Start at P(end) = 1%, about one step in a MinAtar episode, not at 1/2: a continuation
        # of 1/2 would halve every searched child's value against the unsearched ones.
        last = [m for m in self.termination_net.modules() if isinstance(m, nn.Linear)][-1]
        nn.init.zeros_(last.weight)
        nn.init.constant_(last.bias, math.log(0.01 / 0.99))

    def _build_projection(self, c: NetworkConfig) -> None:
        # EfficientZero's SimSiam heads (FIDELITY E1): a 3-layer projector with batch norm,
        # then a 2-layer predictor on the online branch only.
        size = c.projection_size
        hidden = c.predictor_hidden_size or max(size // 2, 1)
        self.projector = nn.Sequential(
            nn.Flatten(),
            nn.Linear(math.prod(self.latent_shape), size),
            nn.BatchNorm1d(size),
            nn.ReLU(),
            nn.Linear(size, size),
            nn.BatchNorm1d(size),
            nn.ReLU(),
            nn.Linear(size, size),
            nn.BatchNorm1d(size),
        )
        self.projection_predictor = nn.Sequential(
            nn.Linear(size, hidden), nn.BatchNorm1d(hidden), nn.ReLU(), nn.Linear(hidden, size)
        )

    # -- the three functions --

    def representation(self, observation: torch.Tensor) -> torch.Tensor:
        """h: observations [B, *observation_shape] -> hidden states [B, *latent_shape] in [0, 1]."""
        x = observation.float()
        if self.input_scale is not None:
            x = x * self.input_scale.view(-1, *([1] * (x.dim() - 2)))
        if self.backbone == "mlp":
            x = x.flatten(1)
        return scale_hidden_state(self.repr_net(x))

    def dynamics(
        self, hidden: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """g: (hidden [B, *latent], action [B]) -> (next hidden [B, *latent], reward [B, R])."""
        next_hidden = self.next_state(hidden, action)
        return next_hidden, self.reward(next_hidden)

    def next_state(self, hidden: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """g's state half: (hidden [B, *latent], action [B]) -> next hidden [B, *latent]."""
        if self.action_planes is not None:
            x = torch.cat([hidden, self.action_planes[action.long()].to(hidden.dtype)], dim=1)
        else:
            one_hot = nn.functional.one_hot(action.long(), self.num_actions).to(hidden.dtype)
            if hidden.dim() == 2:
                x = torch.cat([hidden, one_hot], dim=1)
            else:
                planes = one_hot[:, :, None, None].expand(-1, -1, *hidden.shape[2:])
                x = torch.cat([hidden, planes], dim=1)
        y = self.dyn_net(x)
        if self.dyn_out is not None:
            y = self.dyn_out(y).view(len(y), self.num_actions, -1)
            y = y[torch.arange(len(y), device=y.device), action.long()]
        return scale_hidden_state(y)

    def reward(self, next_hidden: torch.Tensor) -> torch.Tensor:
        """g's reward half: next hidden states [B, *latent] -> reward logits [B, R]; a value-prefix
        network's prefix from the reset state, which is the one step's reward."""
        if self.value_prefix_horizon:
            return self.value_prefix(next_hidden)[0]
        return self.reward_net(next_hidden)

    def value_prefix(
        self, next_hidden: torch.Tensor, state: LSTMState | None = None
    ) -> tuple[torch.Tensor, LSTMState]:
        """The value prefix one step on from LSTM `state` (h, c) [B, lstm_hidden_size] each (None:
        the reset state): next hidden [B, *latent] -> (prefix logits [B, R], the new state)."""
        if not self.value_prefix_horizon:
            raise ValueError("this network predicts per-step rewards: set network.value_prefix")
        return self.reward_net(next_hidden, state)

    def value_prefix_unroll(self, states: torch.Tensor, per_step: bool = False) -> torch.Tensor:
        """Prefix logits [K, B, R] along unrolled states s^1..s^K [K, B, *latent], the LSTM reset
        before k = 1 and after every network.lstm_horizon_len steps (`ValuePrefixHead.unroll`)."""
        if not self.value_prefix_horizon:
            raise ValueError("this network predicts per-step rewards: set network.value_prefix")
        return self.reward_net.unroll(states, self.value_prefix_horizon, per_step)

    def termination(self, hidden: torch.Tensor) -> torch.Tensor:
        """Logits [B] of P(the step into hidden [B, *latent] ended the episode)."""
        if self.termination_net is None:
            raise ValueError("this network has no termination head: set network.termination_head")
        return self.termination_net(hidden).squeeze(-1)

    def prediction(self, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """f: hidden [B, *latent] -> (policy logits [B, A], value logits [B, V])."""
        return self.policy_net(hidden), self.value_net(hidden)

    def project(self, hidden: torch.Tensor, online: bool) -> torch.Tensor:
        """Hidden states [N, *latent] -> projections [N, projection_size]; `online` adds the
        predictor (the dynamics branch of the consistency loss), the target branch has none."""
        if self.projector is None:
            raise ValueError("this network has no projector: set network.projection_size")
        z = self.projector(hidden)
        return self.projection_predictor(z) if online else z

    # -- inference --

    def initial_inference(self, observation: torch.Tensor) -> NetworkOutput:
        """h then f on observations [B, *observation_shape]."""
        hidden = self.representation(observation)
        policy_logits, value_logits = self.prediction(hidden)
        batch = observation.shape[0]
        reward_logits = torch.zeros(batch, self.reward_head.size, device=hidden.device)
        return NetworkOutput(
            hidden=hidden,
            value=self.value_head.to_scalar(value_logits),
            reward=torch.zeros(batch, device=hidden.device),
            policy_logits=policy_logits,
            value_logits=value_logits,
            reward_logits=reward_logits,
        )

    def recurrent_inference(
        self, hidden: torch.Tensor, action: torch.Tensor, lstm_state: LSTMState | None = None
    ) -> NetworkOutput:
        """g then f on hidden states [B, *latent] and actions [B].

        A value-prefix network's `reward` is the prefix stepped on from `lstm_state` (None: the
        reset state, so the one step's reward), and its new state comes back in `lstm_state`.
        """
        next_hidden = self.next_state(hidden, action)
        new_state = None
        if self.value_prefix_horizon:
            reward_logits, new_state = self.value_prefix(next_hidden, lstm_state)
        else:
            reward_logits = self.reward(next_hidden)
        policy_logits, value_logits = self.prediction(next_hidden)
        continuation = None
        if self.termination_net is not None:
            continuation = torch.sigmoid(-self.termination(next_hidden))
        return NetworkOutput(
            hidden=next_hidden,
            value=self.value_head.to_scalar(value_logits),
            reward=self.reward_head.to_scalar(reward_logits),
            policy_logits=policy_logits,
            value_logits=value_logits,
            reward_logits=reward_logits,
            continuation=continuation,
            lstm_state=new_state,
        )
