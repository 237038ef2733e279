"""EfficientZero's off-policy correction (FIDELITY E3): n-step horizons that shrink with age."""

import numpy as np
import pytest

from muzero.config import ReplayConfig
from muzero.replay.buffer import ReplayBuffer
from muzero.replay.records import GameRecord
from muzero.replay.targets import n_step_values, ply_discount


def record(length: int, offset: float = 0.0, terminated: bool = True, explored=None):
    """rewards[t] = t + 1, nu_t = 10 t, observations t + offset."""
    t = np.arange(length)
    return GameRecord(
        observations=(t[:, None] + offset).astype(np.float32),
        actions=(t % 3).astype(np.int64),
        rewards=(t + 1).astype(np.float32),
        to_play=np.zeros(length, np.int8),
        legal_masks=np.ones((length, 3), bool),
        root_values=(10.0 * t).astype(np.float32),
        policy_targets=np.full((length, 3), 1 / 3, np.float32),
        terminated=terminated,
        explored=explored,
    )


def aged_buffer(td_steps=3, age_tau=4, discount=1.0, two_player=False, **replay):
    config = ReplayConfig(td_steps=td_steps, td_steps_schedule="age", age_tau=age_tau, **replay)
    return ReplayBuffer(config, (1,), np.float32, 3, discount=discount, two_player=two_player)


def test_horizon_shrinks_with_age_golden_values():
    """l = clip(3 - age // 4, 1, 3), age = positions added since (1 for the newest)."""
    buffer = aged_buffer()
    buffer.add(record(8))
    index = np.arange(8)
    # ages 8, 7, ..., 1
    np.testing.assert_array_equal(buffer.td_horizon(index), [1, 2, 2, 2, 2, 3, 3, 3])
    buffer.add(record(4, offset=100))  # the first record is now 4 positions older
    np.testing.assert_array_equal(buffer.td_horizon(index), [1, 1, 1, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(buffer.td_horizon(index[:4] + 8), [2, 3, 3, 3])
    # Ages count from every position ever added, evicted ones too: the same four positions,
    # alone in a buffer that evicted the first record, keep their horizons.
    small = aged_buffer(capacity=10)
    small.add(record(8))
    small.add(record(4, offset=100))
    assert len(small) == 4
    np.testing.assert_array_equal(small.td_horizon(index[:4]), [2, 3, 3, 3])


def sampled_targets(buffer, num_unroll=0, **options):
    batch = buffer.sample(256, num_unroll, np.random.default_rng(0), **options)
    return batch, batch.observation[:, 0].astype(int)


def test_value_targets_follow_the_aged_horizon_golden_values():
    """z_t = sum_{i<l} u_{t+1+i} + nu_{t+l}, with l from the golden horizons above; the last
    windows reach the terminated game's end and close on the absorbing 0."""
    buffer = aged_buffer()
    buffer.add(record(8))
    batch, t = sampled_targets(buffer)
    table = dict(zip(t.tolist(), batch.target_value[:, 0].tolist(), strict=True))
    assert [table[i] for i in range(8)] == [11, 35, 47, 59, 71, 21, 15, 8]
    # The fixed schedule's n = 3 everywhere: 1 + 2 + 3 + nu_3 = 36 at t = 0.
    fixed = ReplayBuffer(ReplayConfig(td_steps=3), (1,), np.float32, 3, 1.0, False)
    fixed.add(record(8))
    batch, t = sampled_targets(fixed)
    assert dict(zip(t.tolist(), batch.target_value[:, 0].tolist(), strict=True))[0] == 36


def test_bootstrap_observation_moves_with_the_horizon():
    """For a learner-closed target ("target"), the bootstrap observation is the one at t + k + l
    (or the record's last step near a cut), and closing with nu rebuilds the stored-value z."""
    buffer = aged_buffer(value_bootstrap="target")
    buffer.add(record(8))
    batch, t = sampled_targets(buffer, 2, bootstrap_observations=True)
    horizon = buffer.td_horizon(batch.index)
    real = batch.policy_mask > 0
    step = np.minimum(t[:, None] + np.arange(3) + horizon[:, None], 7)
    np.testing.assert_array_equal(batch.bootstrap_observation[..., 0][real], step[real])
    closed = (
        batch.value_reward_sum
        + batch.bootstrap_discount * 10.0 * batch.bootstrap_observation[..., 0]
    )
    np.testing.assert_allclose(closed, batch.target_value, atol=1e-4)
    assert (batch.bootstrap_discount[~real] == 0).all()


@pytest.mark.parametrize("two_player", [False, True])
def test_aged_windows_follow_the_fixed_rules_at_their_horizon(two_player):
    """Terminated and cut records, exploratory moves and two-player signs: every sampled
    z_{t+k} is `n_step_values` of its record at the sample's own horizon l."""
    discount = 0.9
    buffer = aged_buffer(td_steps=4, age_tau=5, discount=discount, two_player=two_player)
    explored = np.zeros(9, bool)
    explored[[2, 6]] = True
    records = [
        record(9, terminated=True, explored=explored),
        record(6, offset=100, terminated=False),
        record(7, offset=200, terminated=True),
    ]
    for r in records:
        buffer.add(r)
    batch, t = sampled_targets(buffer, 3)
    horizon = buffer.td_horizon(batch.index)
    assert len(set(horizon.tolist())) >= 3  # the test covers several horizons
    d = ply_discount(discount, two_player)
    for b in range(len(t)):
        which = int(batch.observation[b, 0] // 100)
        r, start = records[which], t[b] - 100 * which
        z = n_step_values(r.rewards, r.root_values, int(horizon[b]), d, r.terminated, r.explored)
        for k in range(4):
            if start + k < len(r.rewards):
                assert batch.target_value[b, k] == pytest.approx(z[start + k], abs=1e-4)
            else:
                assert batch.target_value[b, k] == 0


def test_fresh_data_keeps_the_full_horizon_and_the_fixed_targets():
    """Data younger than tau has l = td_steps: the aged schedule's batch is the fixed one's."""
    batches = []
    for schedule in ("fixed", "age"):
        config = ReplayConfig(td_steps=3, td_steps_schedule=schedule, age_tau=1000)
        buffer = ReplayBuffer(config, (1,), np.float32, 3, discount=0.9, two_player=False)
        buffer.add(record(6, terminated=False))
        buffer.add(record(5, offset=100))
        batches.append(buffer.sample(64, 3, np.random.default_rng(3), bootstrap_observations=True))
    fixed, aged = batches
    for name in ("target_value", "value_reward_sum", "bootstrap_discount"):
        np.testing.assert_allclose(getattr(aged, name), getattr(fixed, name), atol=1e-5)
    np.testing.assert_array_equal(aged.bootstrap_observation, fixed.bootstrap_observation)


def test_age_schedule_needs_an_n_step_horizon():
    with pytest.raises(ValueError, match="td_steps >= 1"):
        aged_buffer(td_steps=0)
