"""Value and reward targets against hand-computed values (FIDELITY 8.4)."""

import numpy as np
import pytest

from muzero.replay.targets import n_step_values, n_step_windows, ply_discount, reward_targets

REWARDS = np.array([1, 0, 2, 0, 0, 1], np.float32)
ROOT_VALUES = np.array([5, 4, 3, 2, 1, 0.5], np.float32)


def test_n_step_golden():
    z = n_step_values(REWARDS, ROOT_VALUES, td_steps=2, discount=0.9)
    np.testing.assert_allclose(z, [3.43, 3.42, 2.81, 0.405, 0.9, 1.0], atol=1e-5)


def test_reward_alignment_golden():
    u = reward_targets(REWARDS)
    np.testing.assert_array_equal(u[:6], [0, 1, 0, 2, 0, 0])
    assert u[6] == 1  # the first absorbing state carries the last real reward


def test_monte_carlo_two_player_outcome():
    # Player 0 moves at even plies; the last mover (ply 4, player 0) wins with +1.
    rewards = np.array([0, 0, 0, 0, 1], np.float32)
    z = n_step_values(rewards, np.zeros(5), td_steps=0, discount=ply_discount(1.0, True))
    np.testing.assert_array_equal(z, [1, -1, 1, -1, 1])


def test_truncated_game_bootstraps_from_last_value():
    z = n_step_values(REWARDS, ROOT_VALUES, td_steps=3, discount=0.5, terminated=False)
    # t = 4: one reward then the bootstrap from nu_5 (the last stored value).
    assert z[4] == pytest.approx(0.0 + 0.5 * 0.5)
    assert z[5] == pytest.approx(0.5)
    assert z[0] == pytest.approx(1 + 0 + 0.25 * 2 + 0.125 * 2)


def test_brute_force_agrees():
    rng = np.random.default_rng(0)
    for _ in range(50):
        length, n, d = int(rng.integers(1, 12)), int(rng.integers(0, 6)), float(rng.uniform(-1, 1))
        r, v = rng.normal(size=length), rng.normal(size=length)
        z = n_step_values(r, v, n, d)
        steps = length if n == 0 else n
        for t in range(length):
            expected = sum(d**i * r[t + i] for i in range(min(steps, length - t)))
            if t + steps < length:
                expected += d**steps * v[t + steps]
            assert z[t] == pytest.approx(expected, abs=1e-4)


def test_window_stops_at_an_exploration_move_golden():
    explored = np.array([0, 0, 1, 0, 0, 0], bool)
    z = n_step_values(REWARDS, ROOT_VALUES, td_steps=3, discount=0.5, explored=explored)
    # t = 0, 1 stop at the random move of step 2 and bootstrap from its search value nu_2 = 3;
    # t = 2 is the random move itself: its target is nu_2. Later steps are unaffected.
    np.testing.assert_allclose(z, [1 + 0.25 * 3, 0.5 * 3, 3, 0.25, 0.5, 1.0], atol=1e-6)


def test_monte_carlo_two_player_stops_at_exploration():
    rewards = np.array([0, 0, 0, 0, 1], np.float32)
    values = np.array([0.1, 0.2, 0.3, 0.4, 0.5], np.float32)
    explored = np.array([0, 0, 0, 1, 0], bool)
    z = n_step_values(rewards, values, 0, ply_discount(1.0, True), explored=explored)
    # Before the random move of ply 3: its value 0.4 seen from ply t's mover, (-1)^(3 - t).
    np.testing.assert_allclose(z, [-0.4, 0.4, -0.4, 0.4, 1.0], atol=1e-6)


def test_brute_force_agrees_with_exploration_cuts():
    rng = np.random.default_rng(1)
    for _ in range(50):
        length, n, d = int(rng.integers(1, 12)), int(rng.integers(0, 6)), float(rng.uniform(-1, 1))
        r, v = rng.normal(size=length), rng.normal(size=length)
        explored = rng.random(length) < 0.3
        terminated = bool(rng.integers(2))
        z = n_step_values(r, v, n, d, terminated=terminated, explored=explored)
        steps = length if n == 0 else n
        for t in range(length):
            end = min(t + steps, length if terminated else length - 1)
            cut = [j for j in range(t, end) if explored[j]]
            end = cut[0] if cut else end
            expected = sum(d ** (i - t) * r[i] for i in range(t, end))
            if end < length:
                expected += d ** (end - t) * v[end]
            assert z[t] == pytest.approx(expected, abs=1e-4)


def test_n_step_windows_golden():
    """Each window's reward sum, and where and with what discount it bootstraps."""
    w = n_step_windows(REWARDS, td_steps=2, discount=0.9)
    np.testing.assert_allclose(w.reward_sum, [1.0, 1.8, 2.0, 0.0, 0.9, 1.0], atol=1e-6)
    np.testing.assert_array_equal(w.bootstrap_index, [2, 3, 4, 5, 5, 5])
    # The windows of t = 4, 5 reach the end of the terminated game: no bootstrap.
    np.testing.assert_allclose(w.bootstrap_discount, [0.81] * 4 + [0.0, 0.0], atol=1e-6)
    # Cut (truncated) at step 5, the last windows close on nu_5 instead.
    cut = n_step_windows(REWARDS, td_steps=2, discount=0.9, terminated=False)
    np.testing.assert_array_equal(cut.bootstrap_index, [2, 3, 4, 5, 5, 5])
    np.testing.assert_allclose(cut.bootstrap_discount, [0.81] * 4 + [0.9, 1.0], atol=1e-6)
    np.testing.assert_allclose(cut.reward_sum[4:], [0.0, 0.0], atol=1e-6)
    # A window stops at an exploration move (step 2) and closes there at discount d^(j - t).
    explored = np.array([0, 0, 1, 0, 0, 0], bool)
    ex = n_step_windows(REWARDS, td_steps=3, discount=0.5, explored=explored)
    np.testing.assert_array_equal(ex.bootstrap_index[:3], [2, 2, 2])
    np.testing.assert_allclose(ex.bootstrap_discount[:3], [0.25, 0.5, 1.0])
    np.testing.assert_allclose(ex.reward_sum[:3], [1.0, 0.0, 0.0])


def test_windows_closed_with_stored_values_are_the_n_step_values():
    rng = np.random.default_rng(1)
    for _ in range(50):
        length, n, d = int(rng.integers(1, 12)), int(rng.integers(0, 6)), float(rng.uniform(-1, 1))
        r, v = rng.normal(size=length), rng.normal(size=length)
        terminated = bool(rng.integers(2))
        explored = rng.random(length) < 0.2
        w = n_step_windows(r, n, d, terminated, explored)
        np.testing.assert_array_equal(w.close(v), n_step_values(r, v, n, d, terminated, explored))
