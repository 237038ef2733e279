"""Frame stacks built at sample time match the actor's; sequences cut from unfinished episodes."""

import numpy as np

from muzero.config import ReplayConfig, load_config
from muzero.environment import build_network, make_game
from muzero.networks.inference import NetworkSearch
from muzero.networks.stacking import (
    FrameStack,
    assemble,
    input_scale,
    stack_from_flat,
    stacked_shape,
)
from muzero.replay.buffer import ReplayBuffer
from muzero.replay.records import GameRecord
from muzero.training.selfplay import SelfPlayActor
from muzero.training.trainer import make_buffer


def test_golden_stack():
    # One record of 3 steps: frames [1, 1, 1] hold 10, 20, 30; actions 1, 2, 0 (A = 3).
    frames = np.array([10, 20, 30], np.uint8).reshape(3, 1, 1, 1)
    actions = np.array([1, 2, 0])
    out = stack_from_flat(frames, actions, np.array([0, 2]), np.array([0, 2]), stack=2)
    assert out.shape == (2, 4, 1, 1) and out.dtype == np.uint8
    # [frame t-1, frame t, action before t-1, action before t]
    np.testing.assert_array_equal(out[:, :, 0, 0], [[0, 10, 0, 0], [20, 30, 1, 2]])
    assert stacked_shape((3, 96, 96), 32) == (128, 96, 96)  # FIDELITY 1.5: 32x3 + 32 planes
    scale = input_scale((3, 96, 96), np.uint8, 32, 18)
    assert scale.shape == (128,) and scale[0] == 1 / 255 and scale[-1] == 1 / 18


def test_assemble_masks_absent_history():
    frames = np.ones((1, 2, 1, 2, 2), np.bool_)
    valid = np.array([[[False, False], [True, True]]])
    out = assemble(frames, np.array([[4, 5]]), valid)
    np.testing.assert_array_equal(out[0, :, 0, 0], [0, 1, 0, 5])


class RecordingSearch(NetworkSearch):
    """Keeps every observation the actor searched from, per game."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.seen: list[np.ndarray] = []

    def run(self, observation, *args, **kwargs):
        self.seen.append(observation.copy())
        return super().run(observation, *args, **kwargs)


def test_sequences_cover_each_step_once_with_the_actors_stacks():
    config = load_config(
        "configs/minatar_breakout.toml",
        [
            "game.stack_frames=3",
            "game.max_moves=40",
            "selfplay.sequence_length=7",
            "selfplay.games_per_actor=2",
            "replay.td_steps=2",
            "replay.prioritized=false",
            "training.num_unroll_steps=1",
            "search.num_simulations=2",
            "network.channels=4",
        ],
    )
    network, probe = build_network(config)
    game = make_game(config, 2, seed=3)
    assert isinstance(game, FrameStack) and game.observation_shape == (4 * 3 + 3, 10, 10)
    search = RecordingSearch(network, config.search, config.game.discount, two_player=False)
    actor = SelfPlayActor(game, search, config, np.random.default_rng(0))
    records: list[GameRecord] = []
    for _ in range(60):
        records += actor.play_move()
    seen = np.stack(search.seen, axis=1)  # [B, moves, C, H, W]
    buffer = make_buffer(config, probe)
    for record in records:
        record.validate()
        assert record.lookahead in (0, 3)  # td_steps + K for cut sequences, 0 at the end
        buffer.add(record)
    # Consecutive records of one episode tile it: each starts sampling where the last stopped.
    ends: dict[int, int] = {}
    for record in sorted(records, key=lambda r: r.episode_start):
        first = record.episode_start + record.context
        if first > 0:
            assert first in ends.values()
        ends[id(record)] = record.episode_start + record.length - record.lookahead
    index = np.flatnonzero(buffer._sampleable.view)
    stacks = stack_from_flat(
        buffer._obs.view, buffer._action.view, index, buffer._offset.view[index], 3
    )
    flat_seen = seen.reshape(-1, *seen.shape[2:])
    seen_set = {s.tobytes() for s in flat_seen}
    assert all(s.tobytes() in seen_set for s in stacks)  # every sampled stack the actor saw
    assert len(index) == sum(r.length - r.context - r.lookahead for r in records)
    batch = buffer.sample(16, 1, np.random.default_rng(1), next_observations=True)
    assert batch.observation.shape == (16, 15, 10, 10)
    assert all(buffer._sampleable.view[batch.index])
    # The stacks at t+1 (consistency targets) are the ones the actor saw at that move too.
    following = batch.next_observation[batch.policy_mask[:, 1] == 1, 0]
    assert len(following) and all(s.tobytes() in seen_set for s in following)


def test_uniform_sampling_skips_context_and_lookahead():
    buffer = ReplayBuffer(ReplayConfig(td_steps=1), (1,), np.float32, 2, 0.99, False)
    record = GameRecord(
        observations=np.arange(6, dtype=np.float32)[:, None],
        actions=np.zeros(6, np.int64),
        rewards=np.ones(6, np.float32),
        to_play=np.zeros(6, np.int8),
        legal_masks=np.ones((6, 2), bool),
        root_values=np.zeros(6, np.float32),
        policy_targets=np.full((6, 2), 0.5, np.float32),
        terminated=False,
        context=2,
        lookahead=1,
    )
    buffer.add(record)
    batch = buffer.sample(200, 0, np.random.default_rng(0))
    assert set(batch.observation[:, 0].tolist()) == {2.0, 3.0, 4.0}


def test_sequence_fields_round_trip_through_the_store(tmp_path):
    from muzero.replay.store import GameWriter, load_directory

    record = GameRecord(
        observations=np.zeros((5, 1, 2, 2), np.uint8),
        actions=np.zeros(5, np.int64),
        rewards=np.ones(5, np.float32),
        to_play=np.zeros(5, np.int8),
        legal_masks=np.ones((5, 2), bool),
        root_values=np.zeros(5, np.float32),
        policy_targets=np.full((5, 2), 0.5, np.float32),
        game_id="a-1",
        terminated=False,
        context=2,
        lookahead=1,
        episode_start=198,
        episode_return=7.0,
    )
    with GameWriter(tmp_path, "a", {"config": ""}) as writer:
        writer.write(record)
        record.game_id, record.episode_return = "a-2", float("nan")
        writer.write(record)
    (first, second), warnings = load_directory(tmp_path)
    assert not warnings
    assert (first.context, first.lookahead, first.episode_start) == (2, 1, 198)
    assert first.episode_return == 7.0 and np.isnan(second.episode_return)
