"""Replay buffer windows, absorbing states, capacity and priorities (FIDELITY 4.2-4.8, 4.13)."""

import numpy as np
import pytest

from muzero.config import ReplayConfig
from muzero.replay.buffer import ReplayBuffer, effective_sample_fraction, priority_beta
from muzero.replay.records import GameRecord


def make_game(length: int, num_actions: int = 3, offset: float = 0.0, terminated=True):
    t = np.arange(length)
    policy = np.zeros((length, num_actions), np.float32)
    policy[t, t % num_actions] = 1.0
    return GameRecord(
        observations=(t[:, None] + offset).astype(np.float32),
        actions=(t % num_actions).astype(np.int64),
        rewards=(t + 1 + offset).astype(np.float32),
        to_play=np.zeros(length, np.int8),
        legal_masks=np.ones((length, num_actions), bool),
        root_values=np.zeros(length, np.float32),
        policy_targets=policy,
        terminated=terminated,
    )


def make_buffer(
    capacity=1000,
    td_steps=1,
    prioritized=False,
    two_player=False,
    value_bootstrap="search",
    absorbing_targets="all",
    **replay,
):
    config = ReplayConfig(
        capacity=capacity,
        td_steps=td_steps,
        prioritized=prioritized,
        value_bootstrap=value_bootstrap,
        absorbing_targets=absorbing_targets,
        **replay,
    )
    return ReplayBuffer(config, (1,), np.float32, 3, discount=1.0, two_player=two_player)


def x_wins_record(game, moves: list[int]) -> GameRecord:
    """The record of five tic-tac-toe `moves` that x wins, played in `game` (one copy), with
    the played move as each policy target."""
    observations, legal = [], []
    for a in moves:
        observations.append(game.observation()[0])
        legal.append(game.legal_mask()[0])
        game.step(np.array([a]))
    return GameRecord(
        observations=np.array(observations),
        actions=np.array(moves, np.int64),
        rewards=np.array([0, 0, 0, 0, 1], np.float32),
        to_play=np.array([0, 1, 0, 1, 0], np.int8),
        legal_masks=np.array(legal),
        root_values=np.zeros(5, np.float32),
        policy_targets=np.eye(9, dtype=np.float32)[moves],
    )


@pytest.mark.parametrize("absorbing_targets", ["first", "all"])
def test_window_with_absorbing_states(absorbing_targets):
    buffer = make_buffer(td_steps=1, absorbing_targets=absorbing_targets)
    buffer.add(make_game(4))
    rng = np.random.default_rng(0)
    batch = buffer.sample(64, 3, rng)
    for i in range(64):
        t = int(batch.observation[i, 0])
        for k in range(4):
            inside = t + k < 4
            assert batch.policy_mask[i, k] == inside
            # A terminated game: the absorbing value 0 is a target at index 4, the state the
            # last real action leads to, and with "all" at every index past it too.
            trained = t + k <= 4 or absorbing_targets == "all"
            assert batch.value_mask[i, k] == trained
            if k >= 1:
                assert batch.reward_mask[i, k] == trained
            # td_steps=1 and zero root values: z_t = u_{t+1} = rewards[t] = t + 1.
            assert batch.target_value[i, k] == (t + k + 1 if inside else 0)
            if k >= 1:
                expected_reward = t + k if t + k - 1 < 4 else 0  # u_{t+k} = rewards[t+k-1]
                assert batch.target_reward[i, k] == expected_reward
            if k < 3 and inside:
                assert batch.actions[i, k] == (t + k) % 3
            # The termination head's target: the step into index 4 ended the game.
            assert batch.terminal[i, k] == (t + k == 4)
        assert batch.target_policy[i, 0].sum() == 1


def test_next_observations_follow_the_sampled_position():
    buffer = make_buffer()
    buffer.add(make_game(4))
    buffer.add(make_game(6, offset=100))
    batch = buffer.sample(64, 3, np.random.default_rng(4), next_observations=True)
    assert batch.next_observation.shape == (64, 3, 1)
    t = batch.observation[:, 0]
    for k in range(1, 4):
        inside = batch.policy_mask[:, k] == 1
        # Observations encode the step (plus the game's offset): t + k inside the game.
        np.testing.assert_array_equal(batch.next_observation[inside, k - 1, 0], t[inside] + k)
    assert (batch.policy_mask[:, 1:] == 0).any()  # some windows ran past a game's end
    assert buffer.sample(8, 3, np.random.default_rng(4)).next_observation is None


def test_truncated_game_masks_values_past_the_cut():
    buffer = make_buffer(td_steps=2)
    buffer.add(make_game(3, terminated=False))
    batch = buffer.sample(32, 4, np.random.default_rng(1))
    t = batch.observation[:, 0].astype(int)
    k = np.arange(5)
    np.testing.assert_array_equal(batch.value_mask, (t[:, None] + k < 3).astype(np.float32))
    assert not batch.terminal.any()  # cut by a time limit: no step ended the episode


def test_capacity_evicts_oldest_whole_games():
    buffer = make_buffer(capacity=10)
    for g in range(5):
        buffer.add(make_game(4, offset=100 * g))
    assert len(buffer) == 8 and buffer.num_games == 2  # whole games, never over capacity
    observations = buffer.sample(200, 0, np.random.default_rng(2)).observation[:, 0]
    assert observations.min() >= 300  # games 0-2 were evicted
    assert buffer.games_added == 5 and buffer.positions_added == 20


def test_prioritized_sampling_follows_priorities():
    buffer = make_buffer(prioritized=True)
    buffer.add(make_game(4))
    buffer.update_priorities(np.arange(4), np.array([0.0, 0.0, 0.0, 1.0]))
    batch = buffer.sample(100, 0, np.random.default_rng(3))
    assert (batch.index == 3).mean() > 0.99
    # P(3) ~ 1 gives the smallest IS weight; weights are normalised by the batch maximum.
    assert batch.weight.max() == pytest.approx(1.0)


@pytest.mark.parametrize(
    "anneal_steps, step, beta",
    [(0, 0, 0.4), (0, 10_000, 0.4), (1000, 0, 0.4), (1000, 500, 0.7), (1000, 1000, 1.0),
     (1000, 5000, 1.0)],
)  # fmt: skip
def test_priority_beta_golden_values(anneal_steps, step, beta):
    # EfficientZero's 0.4 -> 1: linear over the anneal steps, then held; 0 steps: constant.
    config = ReplayConfig(
        priority_beta=0.4, priority_beta_final=1.0, priority_beta_anneal_steps=anneal_steps
    )
    assert priority_beta(step, config) == pytest.approx(beta)


@pytest.mark.parametrize("step, high_weight", [(0, 1.0), (500, 0.5), (1000, 0.25), (2000, 0.25)])
def test_importance_weights_follow_the_annealed_beta(step, high_weight):
    # Priorities [1, 1, 1, 4] (alpha 1): N P(i) = 4/7 and 16/7, so the high-priority position's
    # weight over a low one's is (1/4)^beta, with beta 0 -> 1 over 1000 steps.
    buffer = make_buffer(
        prioritized=True,
        priority_beta=0.0,
        priority_beta_final=1.0,
        priority_beta_anneal_steps=1000,
    )
    buffer.add(make_game(4))
    buffer.update_priorities(np.arange(4), np.array([1.0, 1.0, 1.0, 4.0]))
    batch = buffer.sample(256, 0, np.random.default_rng(0), step=step)
    assert set(batch.index) == {0, 1, 2, 3}
    np.testing.assert_allclose(batch.weight[batch.index < 3], 1.0, rtol=1e-6)
    np.testing.assert_allclose(batch.weight[batch.index == 3], high_weight, rtol=1e-6)


@pytest.mark.parametrize(
    "weight, fraction",
    [([1.0, 1.0, 1.0, 1.0], 1.0), ([1.0, 0.0, 0.0, 0.0], 0.25), ([1.0, 0.5], 0.9)],
)
def test_effective_sample_fraction_golden_values(weight, fraction):
    # (sum w)^2 / (B sum w^2): [1, 0.5] gives 2.25 / 2.5.
    assert effective_sample_fraction(np.array(weight)) == pytest.approx(fraction)


def test_effective_sample_fraction_of_uniform_and_skewed_priorities():
    rng = np.random.default_rng(0)
    buffer = make_buffer(prioritized=True)
    buffer.add(make_game(8))
    buffer.update_priorities(np.arange(8), np.ones(8))
    assert effective_sample_fraction(buffer.sample(64, 0, rng).weight) == pytest.approx(1.0)
    # Priorities a hundred times apart (alpha = beta = 1): the rare low-priority draws get the
    # large weights, and the batch keeps well under all of its samples.
    buffer.update_priorities(np.arange(8), np.array([1e-2] * 4 + [1.0] * 4))
    assert effective_sample_fraction(buffer.sample(4096, 0, rng).weight) < 0.5


def test_empty_buffer_raises():
    with pytest.raises(ValueError, match="empty"):
        make_buffer().sample(1, 1, np.random.default_rng(0))


def test_symmetry_augmentation_is_consistent_with_the_rules():
    """A transformed sample is a real position: replaying transformed actions on the transformed
    board gives the transformed next observation, and policies move with their actions."""
    import games

    game = games.make("tictactoe", num_envs=1)
    config = ReplayConfig(capacity=1000, td_steps=0, augment_symmetries=True)
    buffer = ReplayBuffer(config, (2, 3, 3), np.int8, 9, 1.0, True, game.symmetries())
    rng = np.random.default_rng(0)
    moves = [4, 0, 8, 2, 1]
    buffer.add(x_wins_record(game, moves))
    batch = buffer.sample(200, 1, rng, next_observations=True)
    seen = set()
    for i in range(200):
        if batch.policy_mask[i, 1]:
            # The next observation went through the same symmetry: it is the transformed board
            # after the transformed move, seen by the other player.
            obs, nxt = batch.observation[i], batch.next_observation[i, 0]
            after = (obs[0] - obs[1]).ravel().copy()
            after[batch.actions[i, 0]] = 1
            np.testing.assert_array_equal((nxt[0] - nxt[1]).ravel(), -after)
        # The one-hot policy at k=0 must point at the transformed action actually played.
        assert batch.target_policy[i, 0].argmax() == batch.actions[i, 0]
        obs = batch.observation[i]
        board = obs[0] - obs[1]  # +1 own stones, -1 opponent's
        assert board.ravel()[batch.actions[i, 0]] == 0, (
            "the transformed move lands on an empty cell"
        )
        seen.add(obs.tobytes())
    assert len(seen) > 5  # several symmetries of the same positions were drawn


def test_network_bootstrap_uses_the_network_values():
    """replay.value_bootstrap = "network" bootstraps from f's values, "search" from the search's."""
    game = make_game(5)
    game.root_values = np.full(5, 10.0, np.float32)
    game.network_values = np.full(5, 100.0, np.float32)
    targets = {}
    for mode in ("search", "network"):
        buffer = make_buffer(td_steps=2, value_bootstrap=mode)
        buffer.add(game)
        batch = buffer.sample(64, 0, np.random.default_rng(0))
        t = batch.observation[:, 0].astype(int)
        targets[mode] = dict(zip(t.tolist(), batch.target_value[:, 0].tolist(), strict=True))
    # rewards[t] = t + 1, so z_t = u_{t+1} + u_{t+2} + nu_{t+2}; the last two windows reach the
    # end of the terminated game and bootstrap from the absorbing state's 0.
    golden = {"search": [13, 15, 17, 9, 5], "network": [103, 105, 107, 9, 5]}
    for mode, table in golden.items():
        assert sorted(targets[mode]) == [0, 1, 2, 3, 4]
        assert [targets[mode][t] for t in range(5)] == table, mode
    # Records without network values (older files) fall back to the search values.
    game.network_values = None
    buffer = make_buffer(td_steps=2, value_bootstrap="network")
    buffer.add(game)
    batch = buffer.sample(64, 0, np.random.default_rng(0))
    t = batch.observation[:, 0].astype(int)
    np.testing.assert_array_equal(batch.target_value[:, 0], [targets["search"][i] for i in t])


@pytest.mark.parametrize("terminated", [True, False])
def test_bootstrap_observations_close_to_the_stored_targets(terminated):
    """Reward sum + discount * nu(bootstrap observation) rebuilds every stored z_{t+k}."""
    buffer = make_buffer(td_steps=2)
    games = [make_game(5, terminated=terminated), make_game(3, offset=100.0)]
    for game in games:
        game.root_values = (10.0 + game.observations[:, 0]).astype(np.float32)
        buffer.add(game)
    batch = buffer.sample(64, 3, np.random.default_rng(0), bootstrap_observations=True)
    assert batch.bootstrap_observation.shape == (64, 4, 1)
    # Observations count the step (plus the game's offset), so nu(o) = 10 + o.
    closed = batch.value_reward_sum + batch.bootstrap_discount * (
        10.0 + batch.bootstrap_observation[..., 0]
    )
    np.testing.assert_allclose(closed, batch.target_value, atol=1e-5)
    # Step t + k closes at t + k + 2, or at its game's last step (index L - 1) near the end.
    offset = np.where(batch.observation[:, :1] >= 100, 100.0, 0.0)  # [B, 1]
    t, length = batch.observation[:, :1] - offset, np.where(offset > 0, 3, 5)
    step = np.minimum(t + np.arange(4) + 2, length - 1)
    real = batch.policy_mask > 0
    np.testing.assert_array_equal(batch.bootstrap_observation[..., 0][real], (step + offset)[real])
    # Past the end of a game the target is the absorbing state's 0: no reward, no bootstrap.
    assert (batch.value_reward_sum[~real] == 0).all()
    assert (batch.bootstrap_discount[~real] == 0).all()
    assert buffer.sample(4, 3, np.random.default_rng(0)).bootstrap_observation is None


@pytest.mark.parametrize("absorbing_targets", ["first", "all"])
def test_actions_past_the_first_absorbing_state_train_nothing_unless_all(absorbing_targets):
    """With "first", the random actions that fill the unroll past a game's end get no loss, so
    g learns nothing from them; with "all" they are trained towards value and reward 0."""
    import dataclasses

    import torch

    from muzero.config import NetworkConfig, TrainingConfig
    from muzero.networks import MuZeroNetwork
    from muzero.training.learner import unrolled_loss

    buffer = make_buffer(td_steps=1, absorbing_targets=absorbing_targets)
    buffer.add(make_game(4))
    batch = buffer.sample(32, 3, np.random.default_rng(0))
    t = batch.observation[:, 0].astype(int)
    # Action index j leads to state t + j + 1; from t + j + 1 > 4 on it is past the first
    # absorbing state, 4.
    past = t[:, None] + np.arange(3)[None, :] + 1 > 4
    assert past.any()
    torch.manual_seed(0)
    network = MuZeroNetwork((1,), 3, NetworkConfig(backbone="mlp", hidden_size=16))
    config = TrainingConfig(num_unroll_steps=3)
    changed = dataclasses.replace(
        batch, actions=np.where(past, (batch.actions + 1) % 3, batch.actions)
    )
    before = float(unrolled_loss(network, batch, config).total.detach())
    after = float(unrolled_loss(network, changed, config).total.detach())
    if absorbing_targets == "first":
        assert after == pytest.approx(before, abs=1e-7)
    else:
        assert abs(after - before) > 1e-6


def make_sequence(length: int, context: int, lookahead: int, offset: float = 0.0) -> GameRecord:
    """A record cut from an unfinished episode, as the actor sends it (FIDELITY 4.12)."""
    record = make_game(length, offset=offset, terminated=False)
    record.context, record.lookahead = context, lookahead
    return record


@pytest.mark.parametrize(
    "unit, capacity, held, frames, sampleable",
    [
        # 10 frames each, 5 sampleable: 25 frames hold the newest 2 records, 3 records hold 3.
        ("frames", 25, 2, 20, 10),
        ("records", 3, 3, 30, 15),
    ],
)
def test_capacity_counts_frames_or_records(unit, capacity, held, frames, sampleable):
    buffer = make_buffer(capacity=capacity, capacity_unit=unit)
    for g in range(5):
        buffer.add(make_sequence(10, context=2, lookahead=3, offset=100 * g))
    assert (buffer.num_games, len(buffer), buffer.sampleable_positions) == (
        held,
        frames,
        sampleable,
    )
    observed = buffer.sample(500, 0, np.random.default_rng(0)).observation[:, 0]
    # Only the sampleable steps 2..6 of the newest `held` records are drawn.
    expected = {100 * g + t for g in range(5 - held, 5) for t in range(2, 7)}
    assert set(observed.astype(int).tolist()) == expected


def test_capacity_in_records_keeps_the_newest_whatever_their_lengths():
    buffer = make_buffer(capacity=2, capacity_unit="records")
    for g, length in enumerate([50, 1, 7, 3]):
        buffer.add(make_game(length, offset=100 * g))
    assert (buffer.num_games, len(buffer), buffer.sampleable_positions) == (2, 10, 10)
    assert buffer.games_added == 4 and buffer.positions_added == 61


@pytest.mark.parametrize(
    "sampling, golden",
    [
        # Games of 1 and 3 positions: "position" draws each of the 4 positions 1/4 of the time;
        # "game" draws a game 1/2, then one of its positions.
        ("position", {0: 1 / 4, 100: 1 / 4, 101: 1 / 4, 102: 1 / 4}),
        ("game", {0: 1 / 2, 100: 1 / 6, 101: 1 / 6, 102: 1 / 6}),
    ],
)
def test_uniform_sampling_by_position_or_by_game(sampling, golden):
    buffer = make_buffer(sampling=sampling)
    buffer.add(make_game(1))
    buffer.add(make_game(3, offset=100))
    batch = buffer.sample(60_000, 0, np.random.default_rng(0))
    observed = batch.observation[:, 0].astype(int)
    for value, p in golden.items():
        assert (observed == value).mean() == pytest.approx(p, abs=0.01)
    assert (batch.weight == 1).all()


def test_game_sampling_draws_sampleable_steps_after_eviction():
    """Records drawn uniformly, then one of their sampleable steps: never context or lookahead,
    and still the right steps once older records have been evicted."""
    buffer = make_buffer(capacity=2, capacity_unit="records", sampling="game")
    for g, (length, context, lookahead) in enumerate([(9, 0, 3), (12, 4, 3), (6, 4, 0)]):
        buffer.add(make_sequence(length, context, lookahead, offset=100 * g))
    observed = buffer.sample(4000, 0, np.random.default_rng(1)).observation[:, 0].astype(int)
    record = observed // 100
    assert set(observed.tolist()) == {*range(104, 109), 204, 205}
    assert (record == 1).mean() == pytest.approx(0.5, abs=0.03)


def test_game_sampling_needs_uniform_replay():
    from muzero.config import ConfigError, from_dict

    with pytest.raises(ConfigError, match=r"replay\.sampling.*prioritized"):
        from_dict({"replay": {"prioritized": True, "sampling": "game"}})
    assert from_dict({"replay": {"sampling": "game"}}).replay.sampling == "game"


@pytest.mark.parametrize("source", ["search", "learner"])
def test_priority_source_keeps_or_refreshes_the_insertion_priorities(source):
    # td_steps 1, zero search values: z_t = rewards[t] = t + 1, so the insertion priorities
    # |nu - z| are 1, 2, 3, 4; P = 0.1..0.4, and w = 1 / (N P) over its maximum (beta 1) is
    # 1, 1/2, 1/3, 1/4.
    buffer = make_buffer(prioritized=True, priority_source=source)
    buffer.add(make_game(4))
    rng = np.random.default_rng(0)

    def weights() -> np.ndarray:
        batch = buffer.sample(400, 0, rng)
        assert set(batch.index.tolist()) == {0, 1, 2, 3}
        return np.array([batch.weight[batch.index == i][0] for i in range(4)])

    np.testing.assert_allclose(weights(), [1, 1 / 2, 1 / 3, 1 / 4], rtol=1e-5)
    # The learner's |v0 - z| after a step: equal errors everywhere.
    buffer.update_priorities(np.arange(4), np.array([2.0, 2.0, 2.0, -2.0]))
    golden = [1, 1 / 2, 1 / 3, 1 / 4] if source == "search" else [1, 1, 1, 1]
    np.testing.assert_allclose(weights(), golden, rtol=1e-5)


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_prioritized_sampling_never_draws_context_or_lookahead(alpha):
    """Context and lookahead steps hold priority 0, and 0 ** 0 = 1: alpha 0 must not make them
    sampleable. With alpha 0 the draw is uniform over the sampleable steps, all weights 1."""
    buffer = make_buffer(prioritized=True, priority_alpha=alpha)
    for g in range(2):
        buffer.add(make_sequence(10, context=2, lookahead=3, offset=100 * g))
    batch = buffer.sample(2000, 0, np.random.default_rng(0))
    observed = set(batch.observation[:, 0].astype(int).tolist())
    assert observed == {100 * g + t for g in range(2) for t in range(2, 7)}
    if alpha == 0:
        np.testing.assert_array_equal(batch.weight, 1.0)


def test_reanalyse_rows_follow_their_samples_through_the_symmetries():
    """The observations and legal actions handed out for reanalyse are those of the sample's
    unroll positions, under the same symmetry as the sample's own observation and policy."""
    import games

    game = games.make("tictactoe", num_envs=1)
    config = ReplayConfig(td_steps=0, augment_symmetries=True)
    buffer = ReplayBuffer(config, (2, 3, 3), np.int8, 9, 1.0, True, game.symmetries())
    moves = [4, 0, 8, 2, 1]
    buffer.add(x_wins_record(game, moves))
    batch = buffer.sample(
        200, 2, np.random.default_rng(0), next_observations=True, reanalyse_fraction=0.5
    )
    rows = batch.reanalyse_index
    assert 0 < len(rows) < 200 and batch.reanalyse_observation.shape == (len(rows), 3, 2, 3, 3)
    np.testing.assert_array_equal(batch.reanalyse_observation[:, 0], batch.observation[rows])
    inside = batch.policy_mask[rows] > 0
    np.testing.assert_array_equal(
        batch.reanalyse_observation[:, 1:][inside[:, 1:]],
        batch.next_observation[rows][inside[:, 1:]],
    )
    # The legal actions are the empty cells of each transformed board; the move played is one.
    board = batch.reanalyse_observation[inside]
    empty = (board[:, 0] + board[:, 1]).reshape(-1, 9) == 0
    np.testing.assert_array_equal(batch.reanalyse_legal[inside], empty)
    played = batch.target_policy[rows][inside].argmax(-1)
    assert batch.reanalyse_legal[inside][np.arange(len(played)), played].all()
    assert buffer.sample(8, 2, np.random.default_rng(0)).reanalyse_index is None
