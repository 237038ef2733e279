"""Golden values for the value transform and the two-hot projection (FIDELITY 8.1, 8.2)."""

import pytest
import torch
from hypothesis import given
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


@given(st.floats(-2000, 2000))
def test_support_round_trip(x):
    probs = scalar_to_support(torch.tensor([x], dtype=torch.float64), 300)
    back = support_to_scalar(torch.log(probs.clamp_min(1e-300)), 300)
    assert float(back) == pytest.approx(x, abs=1e-3, rel=1e-5)
