"""MuZeroNetwork shapes, hidden-state scaling and heads (FIDELITY 1.1, 1.2, 2.x)."""

import pytest
import torch

from muzero.config import NetworkConfig
from muzero.networks import MuZeroNetwork, ScalarHead, scale_hidden_state
from muzero.networks.support import inverse_scalar_transform


@pytest.mark.parametrize(
    "shape, backbone, latent",
    [((2, 3, 3), "auto", (8, 3, 3)), ((4,), "auto", (16,)), ((2, 6, 7), "mlp", (16,))],
)
@pytest.mark.parametrize("head", ["scalar", "categorical"])
def test_shapes_and_scaled_hidden_states(shape, backbone, latent, head):
    config = NetworkConfig(
        backbone=backbone,
        hidden_size=16,
        channels=8,
        num_blocks=1,
        value_head=head,
        reward_head=head,
        support_size=10,
    )
    net = MuZeroNetwork(shape, 7, config).eval()
    obs = torch.randn(5, *shape)
    out = net.initial_inference(obs)
    assert out.hidden.shape == (5, *latent)
    assert out.value.shape == (5,) and out.policy_logits.shape == (5, 7)
    assert torch.all(out.reward == 0)
    nxt = net.recurrent_inference(out.hidden, torch.tensor([0, 1, 2, 3, 6]))
    assert nxt.hidden.shape == out.hidden.shape and nxt.reward.shape == (5,)
    assert nxt.value_logits.shape == (5, 1 if head == "scalar" else 21)
    for hidden in (out.hidden, nxt.hidden):
        flat = hidden.flatten(1)
        assert torch.allclose(flat.min(1).values, torch.zeros(5), atol=1e-6)
        assert torch.allclose(flat.max(1).values, torch.ones(5), atol=1e-4)
    if head == "scalar":
        assert torch.all(nxt.value.abs() <= 1)


@pytest.mark.parametrize("backbone", ["mlp", "conv", "resnet"])
def test_untrained_categorical_heads_read_out_zero(backbone):
    # Random last layers read out values of +-10 to +-80 over a support of +-300; zeroed, the
    # logits are uniform and the read-out is 0, however the observation looks.
    config = NetworkConfig(
        backbone=backbone, hidden_size=16, channels=8, num_blocks=1, support_size=300,
        value_head="categorical", reward_head="categorical",
    )  # fmt: skip
    net = MuZeroNetwork((3, 10, 10), 6, config).eval()
    out = net.initial_inference(torch.rand(4, 3, 10, 10) * 5)
    nxt = net.recurrent_inference(out.hidden, torch.tensor([0, 1, 2, 5]))
    for scalar in (out.value, nxt.value, nxt.reward):  # 0 up to float32 sums over 601 bins
        assert torch.all(scalar.abs() < 1e-3)
    assert torch.all(nxt.value_logits == 0) and torch.all(nxt.reward_logits == 0)
    # The zeros are a starting point: the layer still trains.
    nxt.reward_logits[:, 0].sum().backward()
    last = [m for m in net.reward_net.modules() if isinstance(m, torch.nn.Linear)][-1]
    assert last.weight.grad.abs().sum() > 0


def test_scalar_heads_keep_their_random_start():
    net = MuZeroNetwork((4,), 2, NetworkConfig(hidden_size=16)).eval()
    out = net.initial_inference(torch.randn(3, 4))
    assert torch.all(out.value_logits != 0)


def test_scale_hidden_state_constant_input_is_finite():
    s = torch.full((2, 4), 3.0)
    assert torch.all(scale_hidden_state(s) == 0)


def test_action_changes_dynamics():
    net = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(channels=8, num_blocks=1)).eval()
    hidden = net.initial_inference(torch.randn(1, 2, 3, 3)).hidden.repeat(2, 1, 1, 1)
    nxt = net.recurrent_inference(hidden, torch.tensor([0, 8]))
    assert not torch.allclose(nxt.hidden[0], nxt.hidden[1])


def test_resnet_needs_planes():
    with pytest.raises(ValueError, match="needs \\[C, H, W\\]"):
        MuZeroNetwork((4,), 2, NetworkConfig(backbone="resnet"))


def test_heads_losses():
    scalar = ScalarHead("scalar", 1, 0.001)
    assert float(scalar.loss(torch.zeros(1, 1), torch.tensor([1.0]))) == pytest.approx(1.0)
    cat = ScalarHead("categorical", 5, 0.001)
    logits = torch.full((1, 11), -1e9)
    logits[0, 5] = 0.0  # all mass on bin 0
    assert float(cat.to_scalar(logits)) == pytest.approx(0.0, abs=1e-6)
    assert float(cat.loss(logits, torch.tensor([0.0]))) == pytest.approx(0.0, abs=1e-6)


def test_support_step_reaches_both_heads():
    config = NetworkConfig(
        value_head="categorical", reward_head="categorical", support_size=20, support_step=0.1
    )
    network = MuZeroNetwork((4,), 2, config)
    logits = torch.full((1, 41), -30.0)
    logits[0, 20 + 4] = 0.0  # (almost) all mass on the bin at h = 0.4
    expected = float(inverse_scalar_transform(torch.tensor(0.4)))  # 0.96
    for head in (network.value_head, network.reward_head):
        assert float(head.to_scalar(logits)) == pytest.approx(expected, abs=1e-5)
        assert float(head.loss(logits, torch.tensor([expected]))) == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize(
    ("backbone", "shape"), [("mlp", (2, 3, 3)), ("conv", (4, 10, 10)), ("resnet", (2, 3, 3))]
)
def test_projection_shapes(backbone, shape):
    config = NetworkConfig(backbone=backbone, projection_size=12, predictor_hidden_size=5)
    network = MuZeroNetwork(shape, 4, config)
    hidden = network.representation(torch.rand(6, *shape))
    assert network.project(hidden, online=False).shape == (6, 12)
    assert network.project(hidden, online=True).shape == (6, 12)
    assert network.projection_predictor[0].out_features == 5


def test_project_without_projector_says_which_key():
    network = MuZeroNetwork((2, 3, 3), 4, NetworkConfig(backbone="mlp"))
    assert network.projector is None
    with pytest.raises(ValueError, match="network.projection_size"):
        network.project(torch.rand(2, 64), online=False)


def _board_planes(num_actions: int, rows: int, cols: int) -> torch.Tensor:
    """[A, 1, rows, cols]: action a lights cell a (row-major), as tic-tac-toe's."""
    return torch.eye(rows * cols)[:num_actions].view(num_actions, 1, rows, cols)


def test_board_action_planes_enter_g_as_drawn():
    planes = _board_planes(9, 3, 3)
    config = NetworkConfig(channels=8, num_blocks=1)
    net = MuZeroNetwork((2, 3, 3), 9, config, action_planes=planes).eval()
    first_conv = net.dyn_net[0]
    assert first_conv.in_channels == 8 + 1  # one plane, not 9 tiled one-hot planes
    hidden = net.initial_inference(torch.randn(1, 2, 3, 3)).hidden.repeat(2, 1, 1, 1)
    seen = []
    first_conv.register_forward_hook(lambda m, inputs, out: seen.append(inputs[0]))
    net.recurrent_inference(hidden, torch.tensor([4, 7]))
    assert torch.equal(seen[0][:, 8], planes[[4, 7], 0])
    assert torch.equal(seen[0][:, :8], hidden)


def test_onehot_encoding_ignores_the_game_planes():
    config = NetworkConfig(channels=8, num_blocks=1, action_encoding="onehot")
    net = MuZeroNetwork((2, 3, 3), 9, config, action_planes=_board_planes(9, 3, 3))
    assert net.action_planes is None and net.dyn_net[0].in_channels == 8 + 9
    auto = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(), action_planes=_board_planes(9, 3, 3))
    assert auto.backbone == "resnet" and auto.action_planes is not None  # "auto" takes them


@pytest.mark.parametrize(
    ("config", "shape", "planes", "message"),
    [
        (NetworkConfig(backbone="mlp", action_encoding="board"), (2, 3, 3), True, "backbone"),
        (NetworkConfig(action_encoding="board"), (2, 3, 3), False, "draws no action planes"),
        (NetworkConfig(), (2, 3, 4), True, "do not fit"),
    ],
)
def test_bad_action_planes_say_what_is_wrong(config, shape, planes, message):
    drawn = _board_planes(9, 3, 3) if planes else None
    with pytest.raises(ValueError, match=message):
        MuZeroNetwork(shape, 9, config, action_planes=drawn)


def test_build_network_takes_the_board_games_planes():
    from muzero.config import GameConfig, RunConfig
    from muzero.environment import build_network

    resnet = NetworkConfig(backbone="resnet", channels=8, num_blocks=1)
    network, _ = build_network(RunConfig(game=GameConfig(name="connect_four"), network=resnet))
    assert network.action_planes.shape == (7, 1, 6, 7)
    assert network.dyn_net[0].in_channels == 8 + 1


@pytest.mark.parametrize("backbone, shape", [("mlp", (4,)), ("conv", (2, 5, 5))])
def test_per_action_dynamics_output_uses_only_the_actions_weights(backbone, shape):
    config = NetworkConfig(
        backbone=backbone, hidden_size=8, channels=4, dynamics_output="per_action"
    )
    net = MuZeroNetwork(shape, 3, config).eval()
    hidden = net.initial_inference(torch.randn(4, *shape)).hidden
    actions = torch.tensor([0, 1, 2, 1])
    before = net.recurrent_inference(hidden, actions).hidden
    assert before.shape == hidden.shape
    with torch.no_grad():  # rewrite action 2's rows of the output layer (rows 16..23)
        net.dyn_out.weight[16:24] = torch.randn(8, net.dyn_out.in_features)
        net.dyn_out.bias[16:24] = torch.randn(8)
    after = net.recurrent_inference(hidden, actions).hidden
    assert torch.equal(after[[0, 1, 3]], before[[0, 1, 3]])  # actions 0 and 1 are untouched
    assert not torch.allclose(after[2], before[2])
    shared = MuZeroNetwork(shape, 3, NetworkConfig(backbone=backbone, hidden_size=8, channels=4))
    assert shared.dyn_out is None


def test_per_action_dynamics_output_needs_an_mlp_dynamics():
    config = NetworkConfig(channels=8, num_blocks=1, dynamics_output="per_action")
    with pytest.raises(ValueError, match="dynamics_output.*'resnet'"):
        MuZeroNetwork((2, 3, 3), 9, config)


@pytest.mark.parametrize("backbone", ["mlp", "resnet"])
def test_termination_head_gives_a_continuation_after_each_step(backbone):
    import math

    config = NetworkConfig(backbone=backbone, termination_head=True, channels=8, num_blocks=1)
    network = MuZeroNetwork((2, 3, 3), 9, config).eval()
    observation = torch.zeros(4, 2, 3, 3)
    root = network.initial_inference(observation)
    assert root.continuation is None  # nothing ended before the root
    step = network.recurrent_inference(root.hidden, torch.arange(4))
    assert step.continuation.shape == (4,)
    # Untrained, the head says P(end) = 1%, not 1/2, whatever the state.
    torch.testing.assert_close(step.continuation, torch.full((4,), 0.99))
    assert network.termination(step.hidden).shape == (4,)
    assert math.isclose(
        float(network.termination(step.hidden)[0]), math.log(0.01 / 0.99), rel_tol=1e-6
    )
    plain = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone=backbone))
    assert (
        plain.recurrent_inference(
            plain.initial_inference(observation).hidden, torch.arange(4)
        ).continuation
        is None
    )
    with pytest.raises(ValueError, match="termination_head"):
        plain.termination(step.hidden)
