"""Batch norm folded into convs for search: the same function, following the source's weights."""

import numpy as np
import pytest
import torch

from muzero.config import NetworkConfig, SearchConfig
from muzero.networks import MuZeroNetwork
from muzero.networks.fusion import FoldedNetwork, conv_batch_norm_pairs
from muzero.networks.inference import NetworkSearch

NETS = {
    "resnet": ((3, 6, 7), dict(backbone="resnet", channels=8, num_blocks=2, head_channels=2)),
    "atari": (
        (4, 32, 32),
        dict(
            backbone="atari",
            channels=8,
            num_blocks=1,
            downsample_channels=4,
            downsample_blocks=(1, 1, 1),
            value_head="categorical",
            reward_head="categorical",
            support_size=5,
        ),
    ),  # fmt: skip
    "conv": ((3, 10, 10), dict(backbone="conv", channels=4)),
    "mlp": ((5,), dict(backbone="mlp")),
}


def _trained_statistics(name: str) -> MuZeroNetwork:
    """A network whose batch norms hold running statistics far from their initial 0 and 1."""
    shape, kwargs = NETS[name]
    torch.manual_seed(0)
    net = MuZeroNetwork(shape, 4, NetworkConfig(hidden_size=16, **kwargs)).train()
    with torch.no_grad():
        for _ in range(5):
            out = net.initial_inference(torch.randn(32, *shape) * 3 + 1)
            net.recurrent_inference(out.hidden, torch.randint(0, 4, (32,)))
    return net


def _outputs(net: MuZeroNetwork, obs: torch.Tensor, actions: torch.Tensor) -> list[torch.Tensor]:
    with torch.inference_mode():
        root = net.initial_inference(obs)
        step = net.recurrent_inference(root.hidden, actions)
    return [root.hidden, root.policy_logits, root.value_logits, step.hidden, *step[3:]]


@pytest.mark.parametrize("name", list(NETS))
def test_folded_network_computes_the_eval_mode_function(name):
    net = _trained_statistics(name)
    folded = FoldedNetwork(net).refresh()
    norms = (torch.nn.BatchNorm2d,)
    assert not any(isinstance(m, norms) for m in folded.modules())
    expected_pairs = sum(isinstance(m, norms) for m in net.modules())
    assert len(conv_batch_norm_pairs(net)) == expected_pairs  # every batch norm follows a conv
    assert net.training  # the source is left in its own mode
    obs = torch.randn(6, *NETS[name][0]) * 3 + 1
    actions = torch.tensor([0, 1, 2, 3, 0, 1])
    got, want = _outputs(folded, obs, actions), _outputs(net.eval(), obs, actions)
    for g, w in zip(got, want, strict=True):
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-4)


def test_conv_bias_and_statistics_fold_to_golden_values():
    # One channel: y = gamma (w x + b - mu) / sqrt(var + eps) + beta with w=2, b=1, mu=3,
    # var=4 - eps, gamma=5, beta=-1: the folded kernel is 2 * 5/2 = 5, the bias (1-3) * 5/2 - 1.
    block = torch.nn.Sequential(torch.nn.Conv2d(1, 1, 1), torch.nn.BatchNorm2d(1))
    net = MuZeroNetwork((1, 2, 2), 2, NetworkConfig(backbone="resnet", channels=1, num_blocks=0))
    net.repr_net = block
    with torch.no_grad():
        block[0].weight.fill_(2.0)
        block[0].bias.fill_(1.0)
        block[1].running_mean.fill_(3.0)
        block[1].running_var.fill_(4.0 - block[1].eps)
        block[1].weight.fill_(5.0)
        block[1].bias.fill_(-1.0)
    fused = FoldedNetwork(net).refresh().repr_net[0]
    assert fused.weight.item() == pytest.approx(5.0)
    assert fused.bias.item() == pytest.approx(-6.0)


def test_refresh_follows_an_optimizer_step_and_a_loaded_checkpoint():
    net = _trained_statistics("resnet")
    folded = FoldedNetwork(net)
    obs, actions = torch.randn(4, 3, 6, 7), torch.tensor([0, 1, 2, 3])
    before = _outputs(folded.refresh(), obs, actions)[1]
    # A fused optimizer writes parameters without bumping their version counters, so the copy
    # cannot tell by itself that they changed: refresh() recomputes every time.
    optimizer = torch.optim.Adam(net.parameters(), lr=0.1, fused=True)  # as make_optimizer
    net.train()
    net.initial_inference(obs).policy_logits.sum().backward()
    optimizer.step()
    after = _outputs(folded.refresh(), obs, actions)[1]
    assert not torch.allclose(before, after)
    torch.testing.assert_close(after, _outputs(net.eval(), obs, actions)[1], rtol=1e-4, atol=1e-4)
    other = _trained_statistics("resnet")
    with torch.no_grad():
        for p in other.parameters():
            p.add_(0.5)
    net.load_state_dict(other.state_dict())
    torch.testing.assert_close(
        _outputs(folded.refresh(), obs, actions)[1],
        _outputs(other.eval(), obs, actions)[1],
        rtol=1e-4,
        atol=1e-4,
    )


def test_network_search_uses_the_current_weights():
    net = _trained_statistics("resnet")
    search = NetworkSearch(net, SearchConfig(num_simulations=4), 1.0, two_player=True)
    obs = np.random.default_rng(0).normal(size=(3, 3, 6, 7)).astype(np.float32)
    first, _ = search.root_inference(obs)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(-1.0)
    second, _ = search.root_inference(obs)
    with torch.inference_mode():
        want = net.eval().initial_inference(torch.as_tensor(obs)).policy_logits.numpy()
    assert not np.allclose(first.prior_logits, second.prior_logits)
    np.testing.assert_allclose(second.prior_logits, want, rtol=1e-4, atol=1e-4)


def test_network_search_backs_values_up_through_the_termination_head():
    torch.manual_seed(0)
    net = MuZeroNetwork((5,), 4, NetworkConfig(backbone="mlp", termination_head=True)).eval()
    obs = np.random.default_rng(0).normal(size=(3, 5)).astype(np.float32)
    with torch.no_grad():  # a head that is sure some steps end the episode and others do not
        last = net.termination_net[-1]
        last.weight.normal_(0.0, 3.0)
        hidden = net.initial_inference(torch.as_tensor(obs)).hidden.repeat_interleave(4, dim=0)
        after = net.dynamics(hidden, torch.arange(4).repeat(3))[0]
        last.bias.fill_(0.0)
        logits = net.termination(after)
        last.weight.mul_(10.0 / logits.std())
        last.bias.fill_(-float(net.termination(after).median()))
    config = SearchConfig(algorithm="gumbel", num_simulations=4, max_num_considered_actions=4)
    search = NetworkSearch(net, config, 0.9, two_player=False)
    result = search.run(obs, np.ones((3, 4), bool), np.random.default_rng(0), add_noise=False)
    with torch.inference_mode():
        root = net.initial_inference(torch.as_tensor(obs))
        hidden = root.hidden.repeat_interleave(4, dim=0)
        step = net.recurrent_inference(hidden, torch.arange(4).repeat(3))
    continuation = step.continuation.view(3, 4).numpy()
    assert continuation.min() < 0.2 and continuation.max() > 0.8
    q = (step.reward + 0.9 * step.continuation * step.value).view(3, 4).numpy()
    assert (result.visit_counts == 1).all()  # 4 simulations, 4 considered actions: one each
    np.testing.assert_allclose(result.q_values, q, rtol=1e-4, atol=1e-5)
