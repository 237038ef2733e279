"""The value-bias report: stored search and network values against the realised returns."""

import numpy as np
import pytest

from muzero.diagnostics.value_bias import format_value_bias, value_bias
from muzero.replay.records import GameRecord


def episode(rewards, search, network, terminated=True) -> GameRecord:
    n = len(rewards)
    return GameRecord(
        observations=np.zeros((n, 1), np.float32),
        actions=np.zeros(n, np.int64),
        rewards=np.asarray(rewards, np.float32),
        to_play=np.zeros(n, np.int8),
        legal_masks=np.ones((n, 2), bool),
        root_values=np.asarray(search, np.float32),
        policy_targets=np.full((n, 2), 0.5, np.float32),
        terminated=terminated,
        network_values=None if network is None else np.asarray(network, np.float32),
    )


def test_golden_bias_rmse_and_correlation():
    # discount 0.5, rewards [1, 0, 2]: returns [1.5, 1, 2].
    records = [
        episode([1, 0, 2], search=[1.0, 1.0, 1.0], network=[1.5, 1.0, 2.0]),
        episode([1], search=[0.0], network=None),  # no network values: skipped
        episode([5, 5], search=[0.0, 0.0], network=[0.0, 0.0], terminated=False),  # cut: skipped
    ]
    stats = value_bias(records, discount=0.5)
    assert stats["records"] == 1 and stats["steps"] == 3
    assert stats["return_mean"] == pytest.approx(1.5)
    # search - return = [-0.5, 0, -1].
    assert stats["search_bias"] == pytest.approx(-0.5)
    assert stats["search_rmse"] == pytest.approx(np.sqrt(1.25 / 3))
    assert np.isnan(stats["search_corr"])  # a constant value has no correlation
    assert stats["network_bias"] == 0.0 and stats["network_rmse"] == 0.0
    assert stats["network_corr"] == pytest.approx(1.0)


def test_two_player_returns_alternate_sides():
    # The mover's reward 1 on the last of three plies: z = [1, -1, 1] from the side to move.
    records = [episode([0, 0, 1], search=[0.5, -0.5, 0.5], network=[1.0, -1.0, 1.0])]
    stats = value_bias(records, discount=1.0, two_player=True)
    assert stats["return_mean"] == pytest.approx(1 / 3)
    assert stats["search_bias"] == pytest.approx(-1 / 6)  # errors [-0.5, 0.5, -0.5]
    assert stats["network_bias"] == 0.0 and stats["network_corr"] == pytest.approx(1.0)
    # Read as one player's game the same records have z = [1, 1, 1].
    assert value_bias(records, discount=1.0)["return_mean"] == pytest.approx(1.0)


def test_report_lines_show_a_missing_correlation_as_a_dash():
    stats = value_bias([episode([1, 0, 2], [1.0, 1.0, 1.0], [1.5, 1.0, 2.0])], discount=0.5)
    lines = format_value_bias(stats)
    assert lines[0] == "value bias: terminated records 1, steps 3, mean return 1.500"
    assert lines[1].split() == "search mean 1.000 bias -0.500 rmse 0.645 corr -".split()
    assert lines[2].endswith("corr 1.000")


def test_no_usable_records_is_an_error():
    with pytest.raises(ValueError, match="no terminated records"):
        value_bias([episode([1], search=[0.0], network=None)], discount=0.9)
