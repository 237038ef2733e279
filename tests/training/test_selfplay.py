"""Self-play exploration: random legal moves in place of the search's, smoothed policy targets."""

import numpy as np

from muzero.config import load_config
from muzero.environment import build_network, make_game
from muzero.networks.inference import NetworkSearch
from muzero.training.selfplay import SelfPlayActor, explore, smooth_policy_target


def make_actor(games: int, overrides: list[str]) -> SelfPlayActor:
    """A tic-tac-toe actor of `games` games with an untrained network and config overrides."""
    config = load_config(
        "configs/tictactoe.toml", [f"selfplay.games_per_actor={games}", *overrides]
    )
    network, _ = build_network(config)
    search = NetworkSearch(network, config.search, 1.0, two_player=True)
    return SelfPlayActor(make_game(config, games, seed=0), search, config, np.random.default_rng(0))


def test_explore_off_keeps_the_search_actions():
    action = np.array([1, 2, 3])
    legal = np.ones((3, 9), bool)
    assert explore(action, legal, 0.0, np.random.default_rng(0)) is action


def test_explore_always_plays_uniform_legal_moves():
    rng = np.random.default_rng(0)
    legal = np.zeros((20000, 5), bool)
    legal[:, [0, 2, 4]] = True
    legal[-1] = False  # a finished game keeps its action
    action = np.full(20000, 7)
    out = explore(action, legal, 1.0, rng)
    assert out[-1] == 7 and action[0] == 7, "the input is not modified"
    counts = np.bincount(out[:-1], minlength=5)
    assert counts[1] == counts[3] == 0
    np.testing.assert_allclose(counts[[0, 2, 4]] / 19999, 1 / 3, atol=0.02)


def test_explore_swaps_about_the_given_share():
    rng = np.random.default_rng(1)
    legal = np.zeros((10000, 2), bool)
    legal[:, 1] = True
    out = explore(np.zeros(10000, np.int64), legal, 0.1, rng)
    assert abs(out.mean() - 0.1) < 0.015


def test_actor_marks_the_random_moves_that_replaced_the_search_move():
    records = {}
    for probability in (0.0, 0.5):
        actor = make_actor(
            16, ["search.num_simulations=2", f"selfplay.random_move_probability={probability}"]
        )
        records[probability] = actor.play_games(16)
    assert all(r.explored is None for r in records[0.0])
    marked = [r.explored for r in records[0.5] if r.explored is not None]
    assert marked, "half the moves random: some games must have marked moves"
    share = np.concatenate(
        [r.explored if r.explored is not None else np.zeros(r.length, bool) for r in records[0.5]]
    ).mean()
    # A random move equal to the search's is not marked, so the share is below one half.
    assert 0.15 < share < 0.5


def test_actor_records_the_network_value_of_each_root():
    """network_values[t] is f(h(o_t))'s value, as the search saw it before simulating."""
    actor = make_actor(4, ["search.num_simulations=4"])
    search = actor.search
    records = actor.play_games(4)
    for record in records:
        assert record.network_values is not None
        record.validate()
        root, _ = search.root_inference(record.observations)
        np.testing.assert_allclose(record.network_values, root.value, rtol=1e-5, atol=1e-6)
    # The search's mean differs from f's value once simulations back up other values.
    assert any(not np.allclose(r.network_values, r.root_values) for r in records)


def test_smooth_policy_target_golden_values():
    policy = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.5]], np.float32)
    legal = np.array([[True, True, False, True], [False, True, True, True]])
    out = smooth_policy_target(policy, legal, 0.3)
    # Row 0: 0.7 * 1 + 0.3 / 3 on action 0; the illegal action 2 stays at 0.
    np.testing.assert_allclose(out, [[0.8, 0.1, 0.0, 0.1], [0.0, 0.45, 0.1, 0.45]], rtol=1e-6)
    assert out.dtype == np.float32
    assert smooth_policy_target(policy, legal, 0.0) is policy


def test_actor_stores_the_smoothed_target_with_its_floor():
    actor = make_actor(4, ["search.num_simulations=2", "selfplay.policy_target_smoothing=0.5"])
    for record in actor.play_games(4):
        legal = record.legal_masks
        floor = 0.5 / legal.sum(1, keepdims=True)
        policy = record.policy_targets
        assert (policy[~legal] == 0).all()
        assert (np.where(legal, policy, 1.0) >= np.broadcast_to(floor, legal.shape) - 1e-6).all()
        np.testing.assert_allclose(policy.sum(1), 1.0, rtol=1e-5)
        # Two simulations visit at most two actions: with three or more legal, the unvisited
        # ones sit at the floor.
        at_floor = legal & np.isclose(policy, np.broadcast_to(floor, legal.shape))
        wide = legal.sum(1) >= 3
        assert wide.any() and (at_floor.sum(1)[wide] >= legal.sum(1)[wide] - 2).all()
