"""MuZero Reanalyse in the learner: fresh searches on a share of each batch (FIDELITY 5.1-5.3)."""

import copy
import dataclasses

import numpy as np
import pytest
import torch

from muzero.config import (
    ConfigError,
    NetworkConfig,
    ReplayConfig,
    RunConfig,
    SearchConfig,
    TrainingConfig,
    from_dict,
)
from muzero.networks import MuZeroNetwork
from muzero.networks.inference import NetworkSearch
from muzero.replay.buffer import ReplayBuffer
from muzero.replay.records import GameRecord
from muzero.training.learner import (
    Learner,
    Reanalyse,
    reanalyse_targets,
    sample_batch,
    unrolled_loss,
)
from muzero.training.trainer import make_reanalyse, uses_target_network

K = 2
SEARCH = SearchConfig(num_simulations=8)


def make_record(seed: int, length: int = 6) -> GameRecord:
    """A two-player game on random boards whose stored policy, one-hot on the last legal action,
    stands for an old network's search."""
    rng = np.random.default_rng(seed)
    legal = rng.random((length, 9)) < 0.6
    legal[:, 4] = True
    last_legal = 8 - np.argmax(legal[:, ::-1], axis=1)
    return GameRecord(
        observations=rng.integers(0, 2, (length, 2, 3, 3)).astype(np.float32),
        actions=last_legal.astype(np.int64),
        rewards=np.eye(length, dtype=np.float32)[-1],  # the last mover wins
        to_play=(np.arange(length) % 2).astype(np.int8),
        legal_masks=legal,
        root_values=np.zeros(length, np.float32),
        policy_targets=np.eye(9, dtype=np.float32)[last_legal],
    )


def make_buffer(**replay) -> ReplayBuffer:
    config = ReplayConfig(td_steps=3, **replay)
    buffer = ReplayBuffer(config, (2, 3, 3), np.float32, 9, discount=1.0, two_player=True)
    for seed in range(3):
        buffer.add(make_record(seed))
    return buffer


def make_network(seed: int = 0) -> MuZeroNetwork:
    torch.manual_seed(seed)
    return MuZeroNetwork((2, 3, 3), 9, NetworkConfig(backbone="mlp"))


def search_alone(network: MuZeroNetwork, observation: np.ndarray, legal: np.ndarray):
    """The search from one root by itself, without noise."""
    search = NetworkSearch(network, SEARCH, 1.0, True)
    return search.run(observation[None], legal[None], np.random.default_rng(0), add_noise=False)


def test_reanalysed_positions_get_the_new_search_visit_distribution():
    network = make_network()
    batch = make_buffer().sample(12, K, np.random.default_rng(0), reanalyse_fraction=1.0)
    search = NetworkSearch(network, SEARCH, 1.0, True)
    fresh, searched = reanalyse_targets(search, batch, np.random.default_rng(1), add_noise=False)
    inside = batch.policy_mask > 0
    assert searched == inside.sum() and not inside.all()  # some windows run past a game's end
    np.testing.assert_array_equal(batch.reanalyse_index, np.arange(12))
    changed = 0
    for i, k in zip(*np.nonzero(inside), strict=True):
        observation, legal = batch.reanalyse_observation[i, k], batch.reanalyse_legal[i, k]
        expected = search_alone(network, observation, legal).policy_target[0]
        np.testing.assert_allclose(fresh.target_policy[i, k], expected, atol=1e-6)
        # Visits of 8 simulations, on the stored legal actions only.
        np.testing.assert_allclose(fresh.target_policy[i, k] * 8, np.round(expected * 8))
        assert (fresh.target_policy[i, k][~legal] == 0).all()
        changed += not np.allclose(fresh.target_policy[i, k], batch.target_policy[i, k])
    assert changed > 0.8 * inside.sum()  # the old network's one-hot targets are gone
    # Absorbing positions past the end keep their targets; the values are not touched.
    np.testing.assert_array_equal(fresh.target_policy[~inside], batch.target_policy[~inside])
    np.testing.assert_array_equal(fresh.target_value, batch.target_value)


def test_reanalysed_policy_targets_are_smoothed_as_the_actors_smooth_theirs():
    network = make_network()
    batch = make_buffer().sample(6, K, np.random.default_rng(0), reanalyse_fraction=1.0)
    search = NetworkSearch(network, SEARCH, 1.0, True)
    plain, _ = reanalyse_targets(search, batch, np.random.default_rng(1), add_noise=False)
    smoothed, _ = reanalyse_targets(search, batch, np.random.default_rng(1), False, 0.2)
    inside = batch.policy_mask > 0
    legal = batch.reanalyse_legal[inside]
    uniform = legal / legal.sum(-1, keepdims=True)
    np.testing.assert_allclose(
        smoothed.target_policy[inside], 0.8 * plain.target_policy[inside] + 0.2 * uniform, atol=1e-6
    )


def test_only_the_chosen_samples_are_reanalysed():
    network = make_network()
    batch = make_buffer().sample(64, K, np.random.default_rng(3), reanalyse_fraction=0.5)
    search = NetworkSearch(network, SEARCH, 1.0, True)
    fresh, searched = reanalyse_targets(search, batch, np.random.default_rng(1), add_noise=False)
    rows = batch.reanalyse_index
    others = np.setdiff1d(np.arange(64), rows)
    assert len(rows) and len(others)
    assert searched == (batch.policy_mask[rows] > 0).sum()
    np.testing.assert_array_equal(fresh.target_policy[others], batch.target_policy[others])
    assert not np.array_equal(fresh.target_policy[rows], batch.target_policy[rows])


def test_reanalysed_value_bootstraps_from_the_fresh_root_value_with_its_sign():
    """value_bootstrap = "reanalyse": z = reward sum + (-1)^n v_root(o_{t+n}), n = 3 here."""
    network = make_network()
    buffer = make_buffer(value_bootstrap="reanalyse", reanalyse_fraction=1.0)
    batch = buffer.sample(
        12, K, np.random.default_rng(0), bootstrap_observations=True, reanalyse_fraction=1.0
    )
    search = NetworkSearch(network, SEARCH, 1.0, True)
    fresh, searched = reanalyse_targets(search, batch, np.random.default_rng(1), add_noise=False)
    closes = batch.bootstrap_discount != 0
    assert set(np.unique(batch.bootstrap_discount[closes]).tolist()) == {-1.0}
    assert searched == (batch.policy_mask > 0).sum() + closes.sum()
    for i, k in zip(*np.nonzero(closes), strict=True):
        root = search_alone(
            network, batch.bootstrap_observation[i, k], batch.reanalyse_bootstrap_legal[i, k]
        ).root_value[0]
        expected = batch.value_reward_sum[i, k] - root
        assert fresh.target_value[i, k] == pytest.approx(expected, abs=1e-5)
    np.testing.assert_array_equal(fresh.target_value[~closes], batch.target_value[~closes])
    # Under "target" the bootstraps stay theta^-'s: the search runs from the unroll positions only.
    batch = make_buffer(value_bootstrap="target").sample(
        12, K, np.random.default_rng(0), bootstrap_observations=True, reanalyse_fraction=1.0
    )
    assert batch.reanalyse_bootstrap_legal is None


def test_reanalyse_fraction_is_met_within_sampling_error():
    buffer = make_buffer()
    rng = np.random.default_rng(0)
    counts = [
        len(buffer.sample(1000, K, rng, reanalyse_fraction=0.3).reanalyse_index) for _ in range(4)
    ]
    sigma = np.sqrt(1000 * 0.3 * 0.7)  # binomial: about 14.5
    assert all(abs(c - 300) < 4 * sigma for c in counts)
    assert len(set(counts)) > 1  # drawn afresh per batch, not a fixed share
    rows = buffer.sample(1000, K, rng, reanalyse_fraction=0.3).reanalyse_index
    assert rows.max() > 900 and rows.min() < 100  # spread over the batch, not its first rows
    assert len(buffer.sample(50, K, rng, reanalyse_fraction=1.0).reanalyse_index) == 50


def test_fraction_zero_changes_nothing_bit_for_bit():
    """With f = 0 the batches are those the buffer gave before reanalyse existed (the golden
    indices and actions of three consecutive batches), and a learner given a reanalyse search
    trains exactly as one without."""
    buffer = make_buffer(reanalyse_fraction=0.0)
    config = TrainingConfig(num_unroll_steps=K, batch_size=6, learning_rate=0.01)
    rng = np.random.default_rng(5)
    batches = [sample_batch(buffer, config, rng, step) for step in range(3)]
    assert all(b.reanalyse_index is None for b in batches)
    golden_index = [[12, 14, 0, 14, 8, 9], [2, 17, 3, 11, 13, 4], [11, 12, 11, 1, 17, 10]]
    assert [b.index.tolist() for b in batches] == golden_index
    golden_actions = [
        [[8, 5], [8, 8], [8, 8], [8, 8], [8, 4], [4, 7]],
        [[7, 8], [6, 8], [8, 8], [7, 7], [5, 8], [8, 8]],
        [[7, 2], [8, 5], [7, 0], [8, 7], [6, 7], [7, 7]],
    ]
    assert [b.actions.tolist() for b in batches] == golden_actions
    plain = Learner(make_network(), config)
    with_search = Learner(make_network(), config, reanalyse=Reanalyse(SEARCH, 1.0, True))
    for batch in batches:
        assert plain.train_step(batch) == with_search.train_step(batch)
    for a, b in zip(plain.network.parameters(), with_search.network.parameters(), strict=True):
        assert torch.equal(a, b)
    assert with_search.target_network is None


@pytest.mark.parametrize("which", ["target", "current"])
def test_learner_trains_on_the_search_of_the_configured_network(which):
    """With "target" the search runs theta^- (the initial weights: no refresh in 3 steps),
    with "current" the weights being trained; the policy loss is that of those targets."""
    network = make_network()
    initial = copy.deepcopy(network)
    config = TrainingConfig(num_unroll_steps=K, learning_rate=0.01, target_update_interval=100)
    reanalyse = Reanalyse(SEARCH, 1.0, True, network=which, add_noise=False)
    learner = Learner(network, config, reanalyse=reanalyse)
    buffer = make_buffer()
    rng = np.random.default_rng(0)
    for _ in range(3):
        learner.train_step(buffer.sample(8, K, rng, reanalyse_fraction=1.0))
    batch = buffer.sample(8, K, rng, reanalyse_fraction=1.0)
    searched_by = initial if which == "target" else network
    expected, positions = reanalyse_targets(
        NetworkSearch(copy.deepcopy(searched_by), SEARCH, 1.0, True),
        batch,
        np.random.default_rng(0),
        add_noise=False,
    )
    twin = copy.deepcopy(network)
    want = unrolled_loss(twin, expected, config).policy
    metrics = learner.train_step(batch)
    assert metrics["policy_loss"] == pytest.approx(want, rel=1e-5)
    assert metrics["reanalyse_positions"] == positions == (batch.policy_mask > 0).sum()
    assert metrics["reanalyse_positions_per_s"] > 0
    assert (learner.target_network is not None) == (which == "target")


def test_a_learner_without_a_search_refuses_reanalyse_batches():
    batch = make_buffer().sample(4, K, np.random.default_rng(0), reanalyse_fraction=1.0)
    learner = Learner(make_network(), TrainingConfig(num_unroll_steps=K))
    with pytest.raises(ValueError, match="reanalyse=Reanalyse"):
        learner.train_step(batch)


def test_config_wires_the_reanalyse_search():
    config = RunConfig()
    assert make_reanalyse(config, None) is None and not uses_target_network(config)
    replay = dataclasses.replace(config.replay, reanalyse_fraction=0.8)
    config = dataclasses.replace(config, replay=replay)
    reanalyse = make_reanalyse(config, type("Probe", (), {"num_players": 2})())
    assert (reanalyse.network, reanalyse.two_player, reanalyse.search) == (
        "target",
        True,
        config.search,
    )
    assert uses_target_network(config)
    with pytest.raises(ConfigError, match="reanalyse_fraction"):
        from_dict({"replay": {"value_bootstrap": "reanalyse"}})
    with pytest.raises(ConfigError, match="out of range"):
        from_dict({"replay": {"reanalyse_fraction": 1.5}})
