"""The unrolled loss: 1/K scaling, halved dynamics gradients, masks (FIDELITY 4.4-4.8, 8.5)."""

import dataclasses
import types

import numpy as np
import pytest
import torch
from torch import nn

from muzero.config import NetworkConfig, ReplayConfig, TrainingConfig
from muzero.networks import MuZeroNetwork, ScalarHead
from muzero.replay.buffer import Batch, ReplayBuffer
from muzero.replay.records import GameRecord
from muzero.training.learner import (
    Learner,
    NonFiniteLossError,
    close_value_targets,
    make_optimizer,
    negative_cosine_similarity,
    recurrent_step_scale,
    scale_gradient,
    termination_loss,
    unrolled_loss,
)

K = 5


class LinearModel(nn.Module):
    """A model whose gradients are easy to follow: s0 = a*o, s_k = s_{k-1} + b, v = c*s."""

    def __init__(self):
        super().__init__()
        self.a = nn.Parameter(torch.tensor(1.0))
        self.b = nn.Parameter(torch.tensor(0.1))
        self.c = nn.Parameter(torch.tensor(0.5))
        self.value_head = ScalarHead("scalar", 1, 0.001)
        self.reward_head = ScalarHead("scalar", 1, 0.001)

    def representation(self, obs):
        return self.a * obs.float()

    def next_state(self, hidden, action):
        return hidden + self.b

    def reward(self, hidden):
        return torch.zeros_like(hidden)

    def dynamics(self, hidden, action):
        nxt = self.next_state(hidden, action)
        return nxt, self.reward(nxt)

    def prediction(self, hidden):
        return torch.zeros(hidden.shape[0], 2), self.c * hidden


def one_step_batch(k_active: int) -> Batch:
    value_mask = np.zeros((1, K + 1), np.float32)
    value_mask[0, k_active] = 1
    policy = np.full((1, K + 1, 2), 0.5, np.float32)
    return Batch(
        observation=np.ones((1, 1), np.float32),
        actions=np.zeros((1, K), np.int64),
        target_value=np.ones((1, K + 1), np.float32),
        target_reward=np.zeros((1, K + 1), np.float32),
        target_policy=policy,
        value_mask=value_mask,
        policy_mask=np.zeros((1, K + 1), np.float32),
        weight=np.ones(1, np.float32),
        index=np.zeros(1, np.int64),
    )


def grads(model, loss):
    model.zero_grad()
    loss.backward()
    return {n: float(p.grad) for n, p in model.named_parameters()}


@pytest.mark.parametrize("recurrent_scale", [0.0, 1.0])
@pytest.mark.parametrize("k", range(K + 1))
def test_gradient_scales(k, recurrent_scale):
    config = TrainingConfig(
        num_unroll_steps=K, reward_loss_weight=0.0, recurrent_loss_scale=recurrent_scale
    )
    model = LinearModel()
    got = grads(model, unrolled_loss(model, one_step_batch(k), config).total)
    # The same loss term computed by hand without any gradient scaling.
    ref = LinearModel()
    s = ref.a * 1.0 + k * ref.b
    plain = grads(ref, (torch.tanh(ref.c * s) - 1.0) ** 2)
    # s_k: the paper's 1/K by default (0), else the configured scale.
    step = 1.0 if k == 0 else (recurrent_scale or 1.0 / K)
    # The head at step k reads the unscaled state: its parameter sees exactly the s_k scale.
    assert got["c"] == pytest.approx(step * plain["c"], rel=1e-5)
    # Each dynamics step after the first halves the gradient into the state it receives.
    halvings = max(k - 1, 0)
    assert got["a"] == pytest.approx(step * 0.5**halvings * plain["a"], rel=1e-5)
    # b enters once per step j = 1..k; the gradient through step j's b passes k - j halvings...
    # ...except that the first step's input is not scaled, so step j sees max(k-j, 0) of them.
    expected_b = sum(0.5 ** max(k - j, 0) for j in range(1, k + 1)) / max(k, 1) if k else 0.0
    assert got["b"] == pytest.approx(step * expected_b * plain["b"], rel=1e-5)


@pytest.mark.parametrize(
    "divisor, recurrent_scale, golden",
    [
        # Windows with 1, 3 and 5 recorded actions (T - t = 1, 3, 7): pc1's 1/len(actions)...
        ("actions", 0.0, [[1.0, 1.0, 1.0], [1.0, 1 / 3, 1 / 5]]),
        # ...the paper text's 1/K for every sample, or a configured constant for every sample.
        ("unroll_steps", 0.0, [[1.0], [1 / 5]]),
        ("actions", 0.5, [[1.0], [0.5]]),
    ],
)
def test_recurrent_step_scale_golden(divisor, recurrent_scale, golden):
    steps_left = np.array([1, 3, 7])
    policy_mask = (np.arange(K + 1)[None, :] < steps_left[:, None]).astype(np.float32)
    config = TrainingConfig(
        num_unroll_steps=K, recurrent_loss_divisor=divisor, recurrent_loss_scale=recurrent_scale
    )
    scale = recurrent_step_scale(policy_mask, K, config)
    first, recurrent = golden
    expected = np.array([first] + [recurrent] * K, np.float32)
    np.testing.assert_allclose(scale.numpy(), expected, rtol=1e-6)


@pytest.mark.parametrize("divisor", ["unroll_steps", "actions"])
def test_recurrent_divisor_scales_the_gradient_of_a_short_window(divisor):
    """A window with two recorded actions (T - t = 2): its value loss at k = 2 weighs 1/2 under
    "actions" (pc1), 1/K under "unroll_steps"."""
    batch = one_step_batch(2)
    batch.policy_mask[0, :2] = 1.0  # states t and t + 1 are real; t + 2 is the absorbing one
    config = TrainingConfig(
        num_unroll_steps=K, reward_loss_weight=0.0, recurrent_loss_divisor=divisor
    )
    model = LinearModel()
    got = grads(model, unrolled_loss(model, batch, config).total)
    ref = LinearModel()
    plain = grads(ref, (torch.tanh(ref.c * (ref.a + 2 * ref.b)) - 1.0) ** 2)
    step = 0.5 if divisor == "actions" else 1.0 / K
    assert got["c"] == pytest.approx(step * plain["c"], rel=1e-5)


def test_actions_divisor_with_first_absorbing_targets_weighs_each_sample_one():
    """pc1's truncated unroll: with `absorbing_targets = "first"` and 1/len(actions), the
    recurrent value losses of every sample of a terminated game weigh 1 in total."""
    from muzero.config import ReplayConfig
    from muzero.replay.buffer import ReplayBuffer
    from muzero.replay.records import GameRecord

    buffer = ReplayBuffer(
        ReplayConfig(td_steps=2, absorbing_targets="first"), (1,), np.float32, 3, 1.0, False
    )
    length = 7
    buffer.add(
        GameRecord(
            observations=np.arange(length, dtype=np.float32)[:, None],
            actions=np.zeros(length, np.int64),
            rewards=np.ones(length, np.float32),
            to_play=np.zeros(length, np.int8),
            legal_masks=np.ones((length, 3), bool),
            root_values=np.zeros(length, np.float32),
            policy_targets=np.full((length, 3), 1 / 3, np.float32),
        )
    )
    batch = buffer.sample(256, K, np.random.default_rng(0))
    t = batch.observation[:, 0].astype(int)
    assert set(t) == set(range(length))  # windows that end 1..7 steps before the game's end
    # Per t: "unroll_steps" trains min(7 - t, K) recurrent steps (the last one the absorbing
    # state), each at 1/K.
    golden = {"actions": [1.0] * 7, "unroll_steps": [1.0, 1.0, 1.0, 0.8, 0.6, 0.4, 0.2]}
    for divisor, by_t in golden.items():
        config = TrainingConfig(num_unroll_steps=K, recurrent_loss_divisor=divisor)
        scale = recurrent_step_scale(batch.policy_mask, K, config).numpy()  # [K + 1, B or 1]
        weight = (scale[1:] * batch.value_mask.T[1:]).sum(0)  # [B]
        np.testing.assert_allclose(weight, np.array(by_t)[t], rtol=1e-6)


def test_scale_gradient_is_identity_forward():
    x = torch.tensor([2.0], requires_grad=True)
    y = scale_gradient(x, 0.25)
    assert float(y.detach()) == 2.0
    y.backward()
    assert float(x.grad) == 0.25


def real_batch(num_actions=9, batch=8):
    rng = np.random.default_rng(0)
    policy = np.eye(num_actions, dtype=np.float32)[rng.integers(0, num_actions, (batch, K + 1))]
    return Batch(
        observation=rng.integers(0, 2, (batch, 2, 3, 3)).astype(np.int8),
        actions=rng.integers(0, num_actions, (batch, K)),
        target_value=rng.choice([-1.0, 0.0, 1.0], (batch, K + 1)).astype(np.float32),
        target_reward=rng.choice([0.0, 1.0], (batch, K + 1)).astype(np.float32),
        target_policy=policy,
        value_mask=np.ones((batch, K + 1), np.float32),
        policy_mask=np.ones((batch, K + 1), np.float32),
        weight=np.ones(batch, np.float32),
        index=np.arange(batch),
    )


@pytest.mark.parametrize("backbone", ["mlp", "resnet"])
@pytest.mark.parametrize("head", ["scalar", "categorical"])
def test_learner_reduces_loss_on_a_fixed_batch(backbone, head):
    torch.manual_seed(0)
    network = MuZeroNetwork(
        (2, 3, 3),
        9,
        NetworkConfig(backbone=backbone, value_head=head, reward_head=head, support_size=5),
    )
    learner = Learner(network, TrainingConfig(num_unroll_steps=K, learning_rate=0.01))
    batch = real_batch()
    first = learner.train_step(batch)["loss"]
    for _ in range(30):
        last = learner.train_step(batch)["loss"]
    assert last < 0.7 * first
    assert learner.step == 31


def test_policy_mask_removes_policy_loss():
    network = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp"))
    batch = real_batch()
    batch.policy_mask[:] = 0
    assert unrolled_loss(network, batch, TrainingConfig(num_unroll_steps=K)).policy == 0.0


def test_non_finite_loss_stops_with_a_clear_message():
    network = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp"))
    batch = real_batch()
    batch.target_value[0, 0] = np.nan
    with pytest.raises(NonFiniteLossError, match="non-finite loss at training step 0"):
        Learner(network, TrainingConfig(num_unroll_steps=K)).train_step(batch)


def test_one_prediction_call_matches_one_call_per_step(monkeypatch):
    """Without batch norm the heads run once over all states (f over K + 1, g's reward over K):
    the same loss and gradients as one dynamics and prediction call per step."""
    torch.manual_seed(0)
    network = MuZeroNetwork(
        (2, 3, 3), 9, NetworkConfig(backbone="mlp", value_head="categorical", support_size=5)
    )
    config = TrainingConfig(num_unroll_steps=K)
    results = []
    for batch_norm in (False, True):
        monkeypatch.setattr(
            "muzero.training.learner._has_batch_norm", lambda _module, bn=batch_norm: bn
        )
        network.zero_grad()
        loss = unrolled_loss(network, real_batch(), config)
        loss.total.backward()
        grads = torch.cat([p.grad.flatten() for p in network.parameters()])
        results.append((loss, grads))
    (batched, batched_grads), (per_step, per_step_grads) = results
    assert batched.total.item() == pytest.approx(per_step.total.item(), rel=1e-6)
    assert (batched.value, batched.reward, batched.policy) == pytest.approx(
        (per_step.value, per_step.reward, per_step.policy), rel=1e-6
    )
    np.testing.assert_allclose(batched.priority, per_step.priority, rtol=1e-6)
    torch.testing.assert_close(batched_grads, per_step_grads, rtol=1e-5, atol=1e-6)


def _decay_one_step(optimizer: str) -> tuple[torch.nn.Linear, torch.Tensor, torch.Tensor]:
    """One step of `optimizer` on a layer whose loss has zero gradient: only decay moves it."""
    torch.manual_seed(0)
    layer = torch.nn.Linear(3, 2)
    weight, bias = layer.weight.detach().clone(), layer.bias.detach().clone()
    config = TrainingConfig(optimizer=optimizer, learning_rate=0.01, weight_decay=0.1)
    opt = make_optimizer(layer, config)
    (0.0 * layer(torch.ones(1, 3)).sum()).backward()
    opt.step()
    return layer, weight, bias


def test_adamw_decays_matrices_by_lr_times_decay_and_spares_biases():
    layer, weight, bias = _decay_one_step("adamw")
    torch.testing.assert_close(layer.weight.detach(), weight * (1 - 0.01 * 0.1))
    torch.testing.assert_close(layer.bias.detach(), bias)


def test_adam_l2_pulls_every_weight_by_about_lr():
    # Why "adamw" exists: Adam normalises the L2 gradient c * theta, so a weight with no loss
    # gradient moves by lr towards zero each step, whatever its size.
    layer, weight, bias = _decay_one_step("adam")
    torch.testing.assert_close(layer.weight.detach(), weight - 0.01 * weight.sign())
    torch.testing.assert_close(layer.bias.detach(), bias - 0.01 * bias.sign())


def test_negative_cosine_similarity_golden_values():
    x = torch.tensor([[1.0, 0.0], [2.0, 0.0], [0.0, 3.0], [1.0, 2.0]])
    y = torch.tensor([[1.0, 1.0], [-3.0, 0.0], [5.0, 0.0], [2.0, 4.0]])
    expected = torch.tensor([-(0.5**0.5), 1.0, 0.0, -1.0])
    torch.testing.assert_close(negative_cosine_similarity(x, y), expected)


def consistency_setup(weight: float = 1.0):
    """A projector network, a batch with next observations and a consistency-only config."""
    torch.manual_seed(0)
    network = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp", projection_size=16))
    batch = real_batch()
    rng = np.random.default_rng(1)
    batch.next_observation = rng.integers(0, 2, (8, K, 2, 3, 3)).astype(np.int8)
    config = TrainingConfig(
        num_unroll_steps=K,
        value_loss_weight=0.0,
        reward_loss_weight=0.0,
        policy_loss_weight=0.0,
        consistency_loss_weight=weight,
    )
    return network, batch, config


def test_consistency_target_branch_carries_no_gradient(monkeypatch):
    """SimSiam's stop-gradient: the loss's gradients equal those with the target branch
    replaced by constants; without the stop-gradient h would also get the target's share."""
    network, batch, config = consistency_setup()
    loss = unrolled_loss(network, batch, config)
    network.zero_grad()
    loss.total.backward()
    got = [p.grad.clone() for p in network.repr_net.parameters()]
    with torch.no_grad():  # one batch per unroll step, as the loss projects them
        obs = torch.as_tensor(batch.next_observation)
        steps = [network.project(network.representation(obs[:, k]), online=False) for k in range(K)]
    constants = iter(steps)
    project = network.project
    monkeypatch.setattr(
        network, "project", lambda h, online: project(h, online) if online else next(constants)
    )
    network.zero_grad()
    unrolled_loss(network, batch, config).total.backward()
    ref = [p.grad for p in network.repr_net.parameters()]
    assert any(float(g.abs().sum()) > 0 for g in got)
    for g, r in zip(got, ref, strict=True):
        torch.testing.assert_close(g, r)


def test_consistency_is_masked_past_the_end():
    network, batch, config = consistency_setup()
    batch.policy_mask[:, 1:] = 0
    assert unrolled_loss(network, batch, config).consistency == 0.0
    batch.policy_mask[:, 2:] = 0
    batch.policy_mask[:, 1] = 1
    before = unrolled_loss(network, batch, config).consistency
    batch.next_observation[:, 1:] = 1 - batch.next_observation[:, 1:]  # only masked steps
    assert unrolled_loss(network, batch, config).consistency == pytest.approx(before, rel=1e-6)


def test_consistency_training_aligns_unrolled_and_observed_states():
    network, batch, config = consistency_setup()
    learner = Learner(network, dataclasses.replace(config, learning_rate=0.001))
    first = learner.train_step(batch)["consistency_loss"]
    for _ in range(200):
        last = learner.train_step(batch)["consistency_loss"]
    assert first > -0.2 and last < -0.5  # mean cosine similarity from about 0 to over 0.5


def test_consistency_needs_next_observations():
    network, batch, config = consistency_setup()
    batch.next_observation = None
    with pytest.raises(ValueError, match="next_observations=True"):
        unrolled_loss(network, batch, config)


def bootstrapping_batch(batch: Batch, seed: int = 1) -> Batch:
    """`batch` with the bootstrap fields a `value_bootstrap = "target"` buffer adds."""
    rng = np.random.default_rng(seed)
    shape = batch.target_value.shape
    # Two-player games bootstrap with (-gamma)^n, negative for odd n.
    discount = rng.choice([0.0, 0.5, 0.9, -0.9], shape).astype(np.float32)
    return dataclasses.replace(
        batch,
        value_reward_sum=rng.normal(size=shape).astype(np.float32),
        bootstrap_discount=discount,
        bootstrap_observation=rng.integers(0, 2, (*shape, *batch.observation.shape[1:])).astype(
            batch.observation.dtype
        ),
    )


def test_close_value_targets_uses_the_network_value_at_the_bootstrap():
    torch.manual_seed(0)
    network = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp"))
    batch = bootstrapping_batch(real_batch())
    closed = close_value_targets(network, batch)
    flat = batch.bootstrap_observation.reshape(-1, 2, 3, 3)
    with torch.no_grad():
        v = network.initial_inference(torch.as_tensor(flat)).value.numpy().reshape(-1, K + 1)
    expected = batch.value_reward_sum + batch.bootstrap_discount * v
    np.testing.assert_allclose(closed.target_value, expected, rtol=1e-5, atol=1e-6)
    # Windows without a bootstrap (the end of a terminated game) are their reward sum exactly.
    none = batch.bootstrap_discount == 0
    np.testing.assert_array_equal(closed.target_value[none], batch.value_reward_sum[none])
    with pytest.raises(ValueError, match="bootstrap_observations=True"):
        close_value_targets(network, real_batch())


class ValueOfStep(nn.Module):
    """f's value is a tenth of the observation: v(o_j) = j / 10 where o_j = j."""

    def initial_inference(self, observation):
        return types.SimpleNamespace(value=observation[:, 0] / 10)


@pytest.mark.parametrize(
    "td_steps, golden",
    [
        # z_t = r_t - (t + 1) / 10 while t + 1 < 5; the last step ends the game on r_4 = 1.
        (1, [-0.1, -0.2, -0.3, -0.4, 1.0]),
        # z_0 = r_0 - r_1 + r_2 - v(o_3), z_1 = -v(o_4); from t = 2 the window reaches the end.
        (3, [-0.3, -0.4, 1.0, -1.0, 1.0]),
        (2, [0.2, 0.3, 0.4, -1.0, 1.0]),  # even n: the bootstrap keeps its sign +1
    ],
)
def test_two_player_value_targets_keep_their_bootstrap_with_its_sign(td_steps, golden):
    """(-gamma)^n is negative for odd n in two-player games; the bootstrap stays, negated."""
    buffer = ReplayBuffer(
        ReplayConfig(td_steps=td_steps, value_bootstrap="target"),
        (1,),
        np.float32,
        2,
        discount=1.0,
        two_player=True,
    )
    rewards = np.array([0, 0, 0, 0, 1], np.float32)  # the last mover wins
    buffer.add(
        GameRecord(
            observations=np.arange(5, dtype=np.float32)[:, None],
            actions=np.zeros(5, np.int64),
            rewards=rewards,
            to_play=(np.arange(5) % 2).astype(np.int8),
            legal_masks=np.ones((5, 2), bool),
            root_values=np.zeros(5, np.float32),
            policy_targets=np.full((5, 2), 0.5, np.float32),
        )
    )
    batch = buffer.sample(64, 2, np.random.default_rng(0), bootstrap_observations=True)
    closed = close_value_targets(ValueOfStep(), batch)
    t = batch.observation[:, 0].astype(int)
    for k in range(3):
        inside = t + k < 5
        expected = np.array(golden)[t[inside] + k]
        np.testing.assert_allclose(closed.target_value[inside, k], expected, atol=1e-6)


def test_target_network_refreshes_every_interval():
    """theta^- is the network as of the last refresh, every `target_update_interval` steps."""
    torch.manual_seed(0)
    network = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp"))
    config = TrainingConfig(num_unroll_steps=K, learning_rate=0.01, target_update_interval=3)
    learner = Learner(network, config)
    batch = bootstrapping_batch(real_batch())

    def params(model):
        return torch.cat([p.detach().flatten() for p in model.parameters()]).clone()

    snapshots = []
    for _ in range(7):
        snapshots.append(params(network))  # before the step: what a refresh now would copy
        learner.train_step(batch)
        assert not torch.equal(params(learner.target_network), params(network))
        refreshed = (learner.step - 1) // 3 * 3  # the step at which the last refresh happened
        assert torch.equal(params(learner.target_network), snapshots[refreshed])
    # Its value is what closes the targets: one step on the closed batch matches.
    twin = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp"))
    twin.load_state_dict(network.state_dict())
    expected = unrolled_loss(twin, close_value_targets(learner.target_network, batch), config)
    assert learner.train_step(batch)["value_loss"] == pytest.approx(expected.value, rel=1e-5)


# --- termination head -----------------------------------------------------------------------------


def termination_setup(pos_weight: float = 1.0):
    torch.manual_seed(0)
    network = MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp", termination_head=True))
    batch = real_batch()
    batch.terminal = np.zeros((8, K + 1), np.float32)
    batch.terminal[0, 2] = 1  # sample 0 ends on its second unrolled step
    batch.policy_mask[0, 2:] = 0
    config = TrainingConfig(num_unroll_steps=K, termination_pos_weight=pos_weight)
    return network, batch, config


def test_termination_loss_golden_values():
    network, batch, config = termination_setup(pos_weight=4.0)
    with torch.no_grad():
        hidden = network.representation(torch.as_tensor(batch.observation))
        unrolled = []
        for k in range(K):
            hidden, _ = network.dynamics(hidden, torch.as_tensor(batch.actions[:, k]))
            unrolled.append(hidden)
        loss = termination_loss(network, torch.stack(unrolled), batch, config)
        logits = network.termination(torch.stack(unrolled).flatten(0, 1)).view(K, 8)
    # The head starts at P(end) = 1% everywhere: zero weights, bias logit(0.01).
    assert torch.allclose(logits, torch.full_like(logits, np.log(0.01 / 0.99)))
    u = np.log(0.01 / 0.99) + np.log(4.0)  # the logit the loss sees
    bce_end = -4.0 * np.log(1 / (1 + np.exp(-u)))  # w * -log sigmoid(u)
    bce_on = -np.log(1 - 1 / (1 + np.exp(-u)))
    assert loss[1, 0] == pytest.approx(bce_end, rel=1e-5)  # step 2 of sample 0 ended the game
    assert loss[0, 0] == pytest.approx(bce_on, rel=1e-5)
    assert torch.all(loss[2:, 0] == 0)  # absorbing states past the end: masked
    assert torch.allclose(loss[:, 1:], torch.full_like(loss[:, 1:], bce_on))


def test_termination_head_reads_out_the_probability_whatever_the_pos_weight():
    # One free logit fitted to targets ending 1 step in 10: the log w the loss adds undoes the
    # pos_weight's odds, so sigmoid(logit) comes out at 0.1 for every w.
    target = torch.zeros(1000)
    target[::10] = 1
    for w in (1.0, 10.0, 100.0):
        logit = torch.zeros((), requires_grad=True)
        optimizer = torch.optim.SGD([logit], lr=0.5)
        for _ in range(500):
            loss = nn.functional.binary_cross_entropy_with_logits(
                (logit + np.log(w)).expand(1000), target, pos_weight=torch.tensor(w)
            )
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        assert float(torch.sigmoid(logit)) == pytest.approx(0.1, abs=0.005)


def test_termination_training_learns_which_step_ends():
    network, batch, config = termination_setup(pos_weight=10.0)
    learner = Learner(network, dataclasses.replace(config, learning_rate=0.01))
    first = learner.train_step(batch)["termination_loss"]
    # Adam at lr 0.01 on one batch is noisy: after 100 steps 9 of 40 unseeded inits missed the
    # bounds below, after 300 steps 1 of 40.
    for _ in range(300):
        last = learner.train_step(batch)["termination_loss"]
    assert last < 0.2 * first
    with torch.no_grad():
        hidden = network.representation(torch.as_tensor(batch.observation[:1]))
        for k in range(2):
            out = network.recurrent_inference(hidden, torch.as_tensor(batch.actions[:1, k]))
            hidden = out.hidden
    assert float(out.continuation[0]) < 0.5  # the step that ended sample 0


def test_termination_head_needs_terminal_targets():
    network, batch, config = termination_setup()
    batch.terminal = None
    with pytest.raises(ValueError, match="terminal"):
        unrolled_loss(network, batch, config)
