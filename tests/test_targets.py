"""Value and reward targets against hand-computed values (FIDELITY 8.4)."""

import numpy as np
import pytest

from muzero.replay.targets import n_step_values, ply_discount, reward_targets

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
