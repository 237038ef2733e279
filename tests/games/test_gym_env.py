"""Single-agent gymnasium adapters: VectorGame semantics, truncation, Atari preprocessing."""

import numpy as np
import pytest

import games
from games.gym_env import EnvSlot, GymnasiumGame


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


def _minatar_game(name: str, sticky_action_prob: float = 0.0) -> tuple[GymnasiumGame, object]:
    """One MinAtar game through the adapter, and MinAtar's own game object inside it."""
    game = games.make(name, 1, seed=0, sticky_action_prob=sticky_action_prob)
    return game, game.slots[0].env.game.env


def test_action_outcomes_find_the_move_into_an_enemy():
    game, inner = _minatar_game("MinAtar/Asterix-v0")
    inner.entities = [None] * 8
    inner.entities[4] = [4, 5, True, False]  # an enemy just left of the player at (5, 5)
    inner.spawn_timer = inner.move_timer = 3  # nothing spawns or moves this frame
    _, fatal = game.action_outcomes(0)
    assert fatal.tolist() == [False, True, False, False, False, False]  # only 'l' (1) kills
    assert inner.entities[4] == [4, 5, True, False] and not inner.terminal  # copies only
    inner.entities[4] = [4, 5, True, True]  # gold there instead: 'l' collects it
    reward, fatal = game.action_outcomes(0)
    assert reward.tolist() == [0, 1, 0, 0, 0, 0] and not fatal.any()


def test_action_outcomes_count_freeway_hits():
    """In Freeway the move into a car's square is the fatal one."""
    game, inner = _minatar_game("MinAtar/Freeway-v0")
    # [x, row, timer, speed]: every car waits 5 frames; one sits in the chicken's column.
    inner.cars = [[0, row, 5, 5] for row in range(1, 9)]
    inner.cars[7] = [4, 8, 5, 5]  # row 8, just above the chicken at the bottom (row 9)
    inner.pos, inner.move_timer = 9, 0
    _, fatal = game.action_outcomes(0)
    assert fatal.tolist() == [False, False, True, False, False, False]  # only 'u' (2) is hit
    assert inner.pos == 9 and inner.cars[7] == [4, 8, 5, 5]  # copies only
    inner.pos = 7  # 'd' steps into the car; 'u' to row 6 is clear
    _, fatal = game.action_outcomes(0)
    assert fatal.tolist() == [False, False, False, False, True, False]
    inner.move_timer = 2  # the chicken cannot move this frame: no move reaches the car
    _, fatal = game.action_outcomes(0)
    assert not fatal.any()


def test_action_outcomes_are_what_the_real_step_does():
    """The copies replay the real step's random spawns: without sticky actions, the outcome
    found for the action played is the step's own reward and end, at every state."""
    game, _ = _minatar_game("MinAtar/Asterix-v0")
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(200):
        reward, fatal = game.action_outcomes(0)
        action = int(rng.integers(6))
        got, done = game.step(np.array([action]))
        assert (got[0], done[0]) == (reward[action], fatal[action])
        if done[0]:
            ends += 1
            game.reset()
    assert ends >= 2  # the ends were checked too, not only the quiet steps


def test_action_outcomes_need_a_minatar_game():
    with pytest.raises(ValueError, match="CartPole-v1: only MinAtar games"):
        games.make("CartPole-v1", 1).action_outcomes(0)
