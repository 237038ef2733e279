"""scripts/value_bias.py: stored search and network values against the realised returns."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent.parent / "scripts"))
from value_bias import value_bias  # noqa: E402

from muzero.replay.records import GameRecord  # noqa: E402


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


def test_no_usable_records_is_an_error():
    with pytest.raises(ValueError, match="no terminated records"):
        value_bias([episode([1], search=[0.0], network=None)], discount=0.9)
