"""EfficientZero's value prefix (FIDELITY E2): the LSTM head, its resets, and the tree's rewards."""

import numpy as np
import pytest
import torch
from torch import nn

from muzero.config import NetworkConfig, SearchConfig
from muzero.networks import MuZeroNetwork
from muzero.networks.inference import NetworkSearch
from muzero.networks.network import NetworkOutput


def prefix_network(
    backbone: str = "mlp", horizon: int = 3, num_actions: int = 3, **kwargs
) -> MuZeroNetwork:
    config = NetworkConfig(
        backbone=backbone, hidden_size=16, channels=4, num_blocks=1, value_prefix=True,
        lstm_hidden_size=8, lstm_horizon_len=horizon, **kwargs,
    )  # fmt: skip
    shape = (4,) if backbone == "mlp" else (2, 3, 3)
    return MuZeroNetwork(shape, num_actions, config)


class CountingPrefix(nn.Module):
    """A hand-set value-prefix model: the LSTM state's first entry counts the steps since its
    reset, and the prefix after c such steps is c^2, so the true step rewards are 1, 3, 5, ..."""

    value_prefix_horizon = 3

    def __init__(self):
        super().__init__()
        self.config = NetworkConfig(lstm_hidden_size=2)
        self.seen: list[float] = []  # the count each call was handed, in call order

    def initial_inference(self, observation: torch.Tensor) -> NetworkOutput:
        batch = len(observation)
        zeros = torch.zeros(batch)
        return NetworkOutput(
            hidden=torch.zeros(batch, 1), value=zeros, reward=zeros,
            policy_logits=torch.zeros(batch, 1), value_logits=zeros[:, None],
            reward_logits=zeros[:, None],
        )  # fmt: skip

    def recurrent_inference(self, hidden, action, lstm_state=None):
        h, c = lstm_state
        self.seen.append(float(h[0, 0]))
        count = h + 1.0
        out = self.initial_inference(hidden)
        return out._replace(reward=count[:, 0] ** 2, lstm_state=(count, c))


def observations(network) -> np.ndarray:
    """Two fixed observations [2, *obs_shape] for `network` (a vector one for test doubles)."""
    if isinstance(network, MuZeroNetwork) and network.backbone != "mlp":
        return np.linspace(-1, 1, 2 * 18, dtype=np.float32).reshape(2, 2, 3, 3)
    return np.linspace(-1, 1, 2 * 4, dtype=np.float32).reshape(2, 4)


def chain_rewards(network, steps: int) -> tuple[list[np.ndarray], NetworkSearch]:
    """The rewards [B] the adapter hands the tree along a one-action game, where the search
    extends a single chain one node deeper per simulation (depth = simulation + 1), and the
    search (whose folded copy of `network` ran)."""
    search = NetworkSearch(network, SearchConfig(num_simulations=steps, pb_c_init=1.0), 1.0, False)
    rewards = []
    recurrent = search._recurrent

    def recording(parent, action, new_node):
        out = recurrent(parent, action, new_node)
        rewards.append(out.reward)
        return out

    search._recurrent = recording
    search.run(
        observations(network), np.ones((2, 1), bool), np.random.default_rng(0), add_noise=False
    )
    return rewards, search


def test_tree_rewards_are_prefix_differences_reset_every_horizon():
    """Prefixes 1, 4, 9 over a horizon of 3, then again from 0: the tree gets the step rewards
    1, 3, 5, 1, 3, 5, 1, and each child starts its LSTM from its parent's state or, after the
    reset at depths 3 and 6, from zero."""
    rewards, search = chain_rewards(CountingPrefix(), 7)
    assert [float(r[0]) for r in rewards] == [1, 3, 5, 1, 3, 5, 1]
    assert all(r[0] == r[1] for r in rewards)
    assert search.model().seen == [0.0, 1.0, 2.0, 0.0, 1.0, 2.0, 0.0]


@pytest.mark.parametrize("backbone", ["mlp", "resnet"])
def test_tree_rewards_follow_the_network_prefix_along_a_path(backbone):
    """The adapter's rewards equal prefix(s^k) - prefix(s^(k-1)) of the network's own LSTM run
    along the same path, with prefix(s^k) alone after each reset (depths 2 and 4 at H = 2)."""
    network = prefix_network(backbone, horizon=2, num_actions=1).eval()
    with torch.no_grad():  # give the untrained net's zeroed read-out a slope to show
        nn.init.normal_([m for m in network.reward_net.fc if isinstance(m, nn.Linear)][-1].weight)
    rewards, _ = chain_rewards(network, 5)
    model = network  # unfolded: the search's folded copy must compute the same function
    with torch.no_grad():
        hidden = model.initial_inference(torch.as_tensor(observations(network))).hidden
        state, previous, expected = None, torch.zeros(2), []
        for depth in range(1, 6):
            hidden = model.next_state(hidden, torch.zeros(2, dtype=torch.int64))
            logits, state = model.value_prefix(hidden, state)
            prefix = model.reward_head.to_scalar(logits)
            expected.append((prefix - previous).numpy())
            previous = prefix
            if depth % 2 == 0:
                state, previous = None, torch.zeros(2)
    np.testing.assert_allclose(np.stack(rewards), np.stack(expected), atol=1e-5)
    assert np.abs(np.stack(rewards)).max() > 1e-3


@pytest.mark.parametrize("backbone", ["mlp", "resnet"])
def test_unroll_resets_the_lstm_every_horizon(backbone):
    """`value_prefix_unroll` over K = 5 at H = 2 is the step-by-step LSTM restarted before k = 1,
    3 and 5; the per-step and the batched forms agree in eval mode."""
    network = prefix_network(backbone, horizon=2).eval()
    states = torch.rand(5, 3, *network.latent_shape)
    with torch.no_grad():
        batched = network.value_prefix_unroll(states, per_step=False)
        stepped = network.value_prefix_unroll(states, per_step=True)
        state, manual = None, []
        for k in range(5):
            logits, state = network.value_prefix(states[k], None if k % 2 == 0 else state)
            manual.append(logits)
        never_reset = network.value_prefix(states[2], network.value_prefix(states[1])[1])[0]
    np.testing.assert_allclose(batched, torch.stack(manual), atol=1e-5)
    np.testing.assert_allclose(stepped, torch.stack(manual), atol=1e-5)
    assert not torch.allclose(batched[2], never_reset, atol=1e-5)  # k = 3 does restart


def test_one_step_calls_read_the_prefix_from_the_reset_state():
    """`reward`, `dynamics` and `recurrent_inference` without a state give the prefix of one
    step from zero, the step's reward, so single-step users of g keep working."""
    network = prefix_network().eval()
    hidden = network.initial_inference(torch.randn(4, 4)).hidden
    action = torch.tensor([0, 1, 2, 0])
    with torch.no_grad():
        out = network.recurrent_inference(hidden, action)
        next_hidden, reward_logits = network.dynamics(hidden, action)
        prefix_logits, state = network.value_prefix(next_hidden)
    torch.testing.assert_close(reward_logits, prefix_logits)
    torch.testing.assert_close(out.reward_logits, prefix_logits)
    torch.testing.assert_close(out.lstm_state[0], state[0])
    assert out.lstm_state[0].shape == (4, 8)


def test_categorical_prefix_head_starts_at_zero_and_per_step_networks_refuse_prefixes():
    network = prefix_network(reward_head="categorical", support_size=10).eval()
    hidden = network.initial_inference(torch.randn(2, 4)).hidden
    out = network.recurrent_inference(hidden, torch.tensor([0, 1]))
    assert torch.all(out.reward_logits == 0)  # EZ zero-initialises the read-out's last layer
    plain = MuZeroNetwork((4,), 3, NetworkConfig(hidden_size=16))
    assert plain.value_prefix_horizon == 0
    assert plain.recurrent_inference(torch.rand(2, 16), torch.tensor([0, 1])).lstm_state is None
    with pytest.raises(ValueError, match="network.value_prefix"):
        plain.value_prefix(torch.rand(2, 16))
