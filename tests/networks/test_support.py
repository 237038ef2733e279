"""Golden values for the value transform and the two-hot projection (FIDELITY 8.1, 8.2)."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from muzero.networks.support import (
    inverse_scalar_transform,
    scalar_to_support,
    scalar_transform,
    support_to_scalar,
    two_hot,
)


@pytest.mark.parametrize(
    "x, expected",
    [(1.0, 0.415214), (3.7, 1.171648), (100.0, 9.149876), (1000.0, 31.638584), (-5.0, -1.454490)],
)
def test_transform_golden(x, expected):
    y = scalar_transform(torch.tensor([x], dtype=torch.float64))
    assert float(y) == pytest.approx(expected, abs=1e-6)


@settings(deadline=None)  # timing varies on a loaded 2-core machine; the values do not
@given(st.floats(-50_000, 50_000))
def test_transform_round_trip(x):
    t = torch.tensor([x], dtype=torch.float64)
    assert float(inverse_scalar_transform(scalar_transform(t))) == pytest.approx(
        x, abs=1e-4, rel=1e-6
    )


def test_two_hot_golden():
    probs = scalar_to_support(torch.tensor([100.0], dtype=torch.float64), 300)[0]
    assert float(probs[300 + 9]) == pytest.approx(0.850124, abs=1e-6)
    assert float(probs[300 + 10]) == pytest.approx(0.149876, abs=1e-6)
    paper = two_hot(torch.tensor([3.7], dtype=torch.float64), 300)[0]
    assert float(paper[303]) == pytest.approx(0.3) and float(paper[304]) == pytest.approx(0.7)
    logits = torch.log(probs.clamp_min(1e-30))
    assert float(support_to_scalar(logits, 300)) == pytest.approx(100.0, abs=1e-3)


def test_two_hot_clips_and_sums_to_one():
    probs = two_hot(torch.tensor([-1000.0, 1000.0, 299.5, 0.0]), 300)
    assert torch.allclose(probs.sum(-1), torch.ones(4))
    assert probs[0, 0] == 1 and probs[1, -1] == 1 and probs[3, 300] == 1
    assert probs[2, -1] == pytest.approx(0.5) and probs[2, -2] == pytest.approx(0.5)


@settings(deadline=None)
@given(st.floats(-2000, 2000))
def test_support_round_trip(x):
    probs = scalar_to_support(torch.tensor([x], dtype=torch.float64), 300)
    back = support_to_scalar(torch.log(probs.clamp_min(1e-300)), 300)
    assert float(back) == pytest.approx(x, abs=1e-3, rel=1e-5)


def test_two_hot_with_a_finer_step_golden():
    # h(1) = 0.415214 lies between bins 0.4 and 0.5 at step 0.1: weights 0.84786 and 0.15214.
    probs = scalar_to_support(torch.tensor([1.0], dtype=torch.float64), 20, step=0.1)[0]
    assert float(probs[20 + 4]) == pytest.approx(0.847860, abs=1e-5)
    assert float(probs[20 + 5]) == pytest.approx(0.152140, abs=1e-5)
    assert float(probs.sum()) == pytest.approx(1.0)
    # Clipping happens at S * step in h-space: h(x) > 2 falls on the last bin.
    assert float(two_hot(torch.tensor([2.5]), 20, step=0.1)[0, -1]) == 1.0


@settings(deadline=None)
@given(st.floats(-10, 10), st.sampled_from([0.05, 0.1, 0.25, 1.0]))  # |h(10)| < 60 * 0.05
def test_support_round_trip_with_a_step(x, step):
    probs = scalar_to_support(torch.tensor([x], dtype=torch.float64), 60, step=step)
    back = support_to_scalar(torch.log(probs.clamp_min(1e-300)), 60, step=step)
    assert float(back) == pytest.approx(x, abs=1e-3, rel=1e-5)
