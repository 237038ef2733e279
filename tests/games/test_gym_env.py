"""Single-agent gymnasium adapters: VectorGame semantics, truncation, Atari preprocessing."""

import sys
from pathlib import Path

import numpy as np
import pytest

import games
from games.gym_env import EnvSlot, GymnasiumGame

sys.path.insert(0, str(Path(__file__).parents[2] / "scripts"))


def test_cartpole_semantics_frozen_reset_and_truncation():
    game = games.make("CartPole-v1", 3, seed=0, max_moves=20)
    assert game.observation_shape == (4,) and game.observation_dtype == np.float32
    assert game.num_actions == 2 and game.num_players == 1 and game.max_moves == 20
    assert (game.to_play() == 0).all() and game.legal_mask().all()
    done_at = np.full(3, -1)
    for t in range(20):
        _, done = game.step(np.zeros(3, np.int64))  # always push left: falls in ~10 steps
        done_at[done] = t
    assert (done_at >= 0).all() and not game.truncated().any()  # fell over: terminated
    frozen = game.observation()
    reward, done = game.step(np.ones(3, np.int64))
    assert not reward.any() and not done.any() and not game.legal_mask().any()
    np.testing.assert_array_equal(game.observation(), frozen)
    game.reset(np.array([True, False, False]))
    assert game.legal_mask()[:, 0].tolist() == [True, False, False]
    # Balancing by hand lasts past 20 steps: the cap is a truncation, not a terminal state.
    game.reset()
    for t in range(20):
        obs = game.observation()
        _, done = game.step((obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(np.int64))
        if t < 19:
            assert not done.any()
    assert done.all() and game.truncated().all()


def test_minatar_observation():
    game = games.make("MinAtar/Breakout-v0", 2, seed=0, sticky_action_prob=0.1)
    assert game.observation_shape == (4, 10, 10) and game.observation_dtype == np.bool_
    assert game.num_actions == 6  # v0: the full action set
    game.step(np.array([0, 5]))
    assert game.observation().shape == (2, 4, 10, 10)


def test_atari_preprocessing_shape():
    game = games.make("ALE/Breakout-v5", 1, seed=0)
    assert game.observation_shape == (3, 96, 96) and game.observation_dtype == np.uint8
    assert game.num_actions == 18 and game.max_moves == 27_000
    small = games.make("ALE/Pong-v5", 1, frame_size=32, grayscale=True)
    assert small.observation_shape == (1, 32, 32)


def test_unknown_ids_list_known_ones():
    with pytest.raises(ValueError, match="CartPole-v1.*MinAtar/Breakout-v0"):
        games.make("CartPole-v9", 1)
    with pytest.raises(ValueError, match="did you mean 'ALE/Breakout-v5'"):
        games.make("ALE/Breakout-v4x", 1)


class FakeEnv:
    """Frame t is t everywhere; reward = action; 3 lives lost at frames 5, 10, 15; ends at 15."""

    max_moves = 100

    def __init__(self):
        import gymnasium

        self.t = 0
        self.actions: list[int] = []
        self.action_space = gymnasium.spaces.Discrete(3)

    def reset(self, seed=None):
        self.t = 0
        return np.full((2, 2, 3), 0, np.uint8), {"lives": 3}

    def step(self, action):
        self.t += 1
        self.actions.append(action)
        lives = 3 - self.t // 5
        frame = np.full((2, 2, 3), self.t, np.uint8)
        return frame, float(action), self.t >= 15, False, {"lives": lives}


def make_slot(**kwargs):
    env = FakeEnv()
    return env, EnvSlot(env, lambda o: o[0, 0, 0], np.random.default_rng(0), **kwargs)


def test_frame_skip_sums_rewards_and_max_pools():
    env, slot = make_slot(frame_skip=4, max_pool=True)
    slot.reset(0)
    frame, reward, terminal, truncated = slot.step(2)
    assert env.actions == [2, 2, 2, 2] and reward == 8.0 and frame == 4
    assert not terminal and not truncated


def test_sticky_actions_repeat_the_previous_action():
    env, slot = make_slot(frame_skip=2, sticky_action_prob=1.0)
    slot.reset(0)
    slot.step(3)
    assert env.actions == [0, 0]  # always sticky: the action before the episode was 0
    env, slot = make_slot(frame_skip=1, sticky_action_prob=0.5)
    slot.reset(0)
    for _ in range(14):
        slot.step(1 - slot.previous_action)  # alternate; sticky frames repeat instead
    repeats = sum(a == b for a, b in zip(env.actions[:-1], env.actions[1:], strict=True))
    assert 2 <= repeats <= 12


def test_noop_starts():
    counts = set()
    for seed in range(20):
        env = FakeEnv()
        slot = EnvSlot(env, lambda o: o[0, 0, 0], np.random.default_rng(seed), noop_max=4)
        slot.reset(0)
        assert set(env.actions) == {0}
        counts.add(len(env.actions))
    assert counts == {1, 2, 3, 4}


def test_life_loss_terminal_continues_the_game():
    env, slot = make_slot(frame_skip=1, life_loss_terminal=True)
    slot.reset(0)
    ends = [t for t in range(5) if slot.step(1)[2]]
    assert ends == [4]  # frame 5: a life is lost
    slot.reset(None)
    assert env.t == 5  # continued, not reset
    ends = [t for t in range(10) if slot.step(1)[2]]
    assert ends == [4, 9]  # the next life, then the real end of the game
    slot.reset(None)
    assert env.t == 0  # a real reset after the game ended
    game = GymnasiumGame("fake", 2, env_factory=FakeEnv, frame_skip=1, max_pool=False)
    for _ in range(15):
        _, done = game.step(np.ones(2, np.int64))
    assert done.all() and not game.truncated().any()


def _minatar_env(name: str):
    """A reset MinAtar env `name` without sticky actions, for the fatal-action probe's tests."""
    import gymnasium
    import minatar.gym

    minatar.gym.register_envs()
    env = gymnasium.make(name, sticky_action_prob=0.0)
    env.reset(seed=0)
    return env


def test_fatal_action_probe_finds_the_move_into_an_enemy():
    """scripts/probe_fatal_actions.py: stepping copies of the game finds exactly the fatal moves."""
    from probe_fatal_actions import pair_wins, step_outcomes

    env = _minatar_env("MinAtar/Asterix-v0")
    game = env.unwrapped.game.env
    game.entities = [None] * 8
    game.entities[4] = [4, 5, True, False]  # an enemy just left of the player at (5, 5)
    game.spawn_timer = game.move_timer = 3  # nothing spawns or moves this frame
    _, fatal = step_outcomes(env)
    assert fatal.tolist() == [False, True, False, False, False, False]  # only 'l' (1) kills
    assert game.entities[4] == [4, 5, True, False] and not game.terminal  # copies only
    q = np.array([0.5, 0.2, 0.9, 0.1, 0.5, 0.5])
    # The fatal action's 0.2 against the safe 0.5, 0.9, 0.1, 0.5, 0.5.
    assert pair_wins(q, fatal) == [True, True, False, True, True]
    game.entities[4] = [4, 5, True, True]  # gold there instead: 'l' collects it
    reward, fatal = step_outcomes(env)
    assert reward.tolist() == [0, 1, 0, 0, 0, 0] and not fatal.any()


def test_fatal_action_probe_counts_freeway_hits():
    """scripts/probe_fatal_actions.py: in Freeway the move into a car's square is the fatal one."""
    from probe_fatal_actions import step_outcomes

    env = _minatar_env("MinAtar/Freeway-v0")
    game = env.unwrapped.game.env
    # [x, row, timer, speed]: every car waits 5 frames; one sits in the chicken's column.
    game.cars = [[0, row, 5, 5] for row in range(1, 9)]
    game.cars[7] = [4, 8, 5, 5]  # row 8, just above the chicken at the bottom (row 9)
    game.pos, game.move_timer = 9, 0
    _, fatal = step_outcomes(env)
    assert fatal.tolist() == [False, False, True, False, False, False]  # only 'u' (2) is hit
    assert game.pos == 9 and game.cars[7] == [4, 8, 5, 5]  # copies only
    game.pos = 7  # 'd' steps into the car; 'u' to row 6 is clear
    _, fatal = step_outcomes(env)
    assert fatal.tolist() == [False, False, False, False, True, False]
    game.move_timer = 2  # the chicken cannot move this frame: no move reaches the car
    _, fatal = step_outcomes(env)
    assert not fatal.any()


def test_fatal_action_probe_by_action_golden_values():
    from probe_fatal_actions import by_action

    fatal = [np.array([True, False, False]), np.array([True, True, False])]
    q = [np.array([0.0, 1.0, 2.0]), np.array([1.0, 0.0, 4.0])]
    assert by_action(fatal, q) == {
        "fatal_rate_by_action": [1.0, 0.5, 0.0],
        "q_mean_by_action": [0.5, 0.5, 3.0],
    }
    assert by_action([], []) == {"fatal_rate_by_action": None, "q_mean_by_action": None}


def test_fatal_action_probe_reference_scores_golden_values():
    """The state-blind reference (prior_auc), the per-action AUC and the Q by outcome."""
    from probe_fatal_actions import auc_by_action, by_outcome, prior_auc, rank_auc

    assert rank_auc(np.array([0.0, 1.0]), np.array([1.0, 2.0])) == 0.875  # 3 wins and a tie of 4
    fatal = [np.array(m) for m in ([True, False, False], [True, True, False], [False, False, True])]
    # Fatal rates [2/3, 1/3, 1/3]: the pairs score 2/2, 1.5/2 (a tie) and 0.5/2 (a loss, a tie).
    assert prior_auc(fatal) == 4 / 6
    assert prior_auc([]) is None
    q = [np.array(v) for v in ([0.0, 1.0, 2.0], [1.0, 0.0, 4.0], [2.0, 0.0, 0.0])]
    # Action 1 is fatal at the second point only: Q 0 against the safe 1 and 0 (a tie).
    assert auc_by_action(fatal, q) == [1.0, 0.75, 1.0]
    assert auc_by_action([np.array([True, False])], [np.array([0.0, 1.0])]) == [None, None]
    out = by_outcome(
        [np.array([True, False, False]), np.array([False, False, False])],
        [np.array([1.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])],  # a fatal reward is "fatal"
        [np.array([0.1, 2.0, 3.0]), np.array([4.0, 5.0, 6.0])],
    )
    assert out == {
        "fatal": [0.1, None, None],
        "reward": [4.0, 2.0, None],
        "neither": [None, 5.0, 4.5],
    }


def test_offline_q_probe_scores_golden_values():
    """scripts/offline_q_probe.py: the choice-point AUC, the pooled per-action AUC and the mean
    Q of fatal, rewarded and other moves."""
    from offline_q_probe import score_q

    q = np.array([[0.0, 1.0], [1.0, 4.0], [2.0, 3.0]])
    fatal = np.array([[True, False], [False, False], [False, True]])
    reward = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    # Choice points: rows 0 (0 < 1, right) and 2 (3 < 2, wrong). Action 0: fatal Q 0 below both
    # safe ones; action 1: fatal Q 3 against safe 1 and 4, one of two: (2 + 1) / 4 pairs.
    assert score_q(q, fatal, reward) == {
        "q_auc": 0.5,
        "fatal_auc": 0.75,
        "q_fatal": 1.5,
        "q_reward": 4.0,
        "q_neither": round(4 / 3, 4),
    }
    none = score_q(q, np.zeros_like(fatal), np.zeros_like(reward))
    assert none["q_auc"] is None and none["fatal_auc"] is None and none["q_fatal"] is None


def test_probe_scores_a_saved_dqn_as_its_q(tmp_path):
    """probe_fatal_actions.py --dqn: a network saved by bench_dqn_minatar.py --save is scored by
    its own Q-values, for both acting and the fatal-move comparison."""
    import torch
    from bench_dqn_minatar import QNetwork, to_planes
    from probe_fatal_actions import DQNScorer

    torch.manual_seed(0)
    net = QNetwork(4, 6)
    torch.save({"game": "asterix", "state_dict": net.state_dict()}, tmp_path / "dqn.pt")
    scorer = DQNScorer(str(tmp_path / "dqn.pt"))
    assert scorer.game.name == "MinAtar/Asterix-v0" and scorer.game.sticky_action_prob == 0.1
    observation = np.random.default_rng(0).random((10, 10, 4)) < 0.2  # MinAtar's [H, W, C]
    logits, q = scorer.scores(observation)
    with torch.no_grad():
        want = net(torch.from_numpy(to_planes(observation)).float()[None])[0].numpy()
    np.testing.assert_allclose(q, want, rtol=1e-6)
    np.testing.assert_array_equal(logits, q)


def test_seaquest_probe_sees_which_shots_pay():
    """scripts/probe_seaquest.py: firing pays only when the sub faces an enemy in its row and
    can shoot; the game itself is not stepped."""
    from probe_seaquest import fire_pays

    env = _minatar_env("MinAtar/Seaquest-v0")
    game = env.unwrapped.game.env
    game.sub_x, game.sub_y, game.sub_or = 5, 3, False  # row 3, facing left
    game.e_fish = [[1, 3, True, 5]]  # [x, row, moving right, move timer]: 4 columns to the left
    assert fire_pays(game, horizon=10)
    assert not fire_pays(game, horizon=3)  # the shot needs 4 frames to reach it
    assert game.e_fish == [[1, 3, True, 5]] and game.f_bullets == []  # copies only
    game.sub_or = True  # facing away from it
    assert not fire_pays(game, horizon=10)
    game.sub_or, game.shot_timer = False, 5  # reloading: 'fire' does nothing
    assert not fire_pays(game, horizon=10)


def test_seaquest_probe_end_causes_and_fire_summary_golden_values():
    from probe_seaquest import end_cause, fire_summary

    env = _minatar_env("MinAtar/Seaquest-v0")
    game = env.unwrapped.game.env
    assert end_cause(game, truncated=True) == "truncated"
    game.terminal = True
    assert end_cause(game, truncated=False) == "surfaced"  # reset leaves the sub at row 0
    game.sub_y, game.oxygen = 4, 0
    assert end_cause(game, truncated=False) == "oxygen"
    game.oxygen = 120
    assert end_cause(game, truncated=False) == "hit"
    out = fire_summary(
        np.array([True, False, False, True]),
        np.array([True, False, True, False]),
        np.array([0.5, 0.1, 0.2, 0.3]),
    )
    assert out == {
        "ready_states": 4,
        "shootable": 2,
        "fire_rate_shootable": 0.5,
        "fire_rate_other": 0.5,
        "q_fire_gain_shootable": 0.4,
        "q_fire_gain_other": 0.15,
        "fire_q_auc": 1.0,  # both shootable gains above both others
    }
    none = fire_summary(np.array([False]), np.array([False]), np.array([0.0]))
    assert none["fire_rate_shootable"] is None and none["fire_q_auc"] is None
