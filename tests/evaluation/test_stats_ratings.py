"""Wilson and bootstrap intervals, and Bradley-Terry ratings on synthetic results."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from muzero.evaluation.ratings import ELO_PER_NAT, PairResult, expected_score, fit_bradley_terry
from muzero.evaluation.stats import bootstrap_interval, return_summary, wilson_interval


def test_wilson_golden_values():
    # 8 of 10: the textbook Wilson 95% interval (0.4902, 0.9433).
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    # 0 of 100: the lower end is 0 and the upper end z^2 / (n + z^2) = 0.0370.
    lo, hi = wilson_interval(0, 100)
    assert lo == 0.0 and hi == pytest.approx(1.959964**2 / (100 + 1.959964**2), abs=1e-6)
    assert wilson_interval(0, 0) == (0.0, 1.0)


@given(st.integers(1, 500), st.data())
def test_wilson_contains_the_rate_and_stays_in_unit_interval(n, data):
    k = data.draw(st.integers(0, n))
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    assert hi - lo > 0


def test_bootstrap_interval_is_reproducible_and_brackets_the_mean():
    values = np.random.default_rng(0).normal(10.0, 2.0, size=400)
    a = bootstrap_interval(values, np.random.default_rng(1))
    b = bootstrap_interval(values, np.random.default_rng(1))
    assert a == b
    assert a[0] < values.mean() < a[1]
    # Close to the normal interval mean +- 1.96 sd / sqrt(n).
    half = 1.96 * values.std(ddof=1) / math.sqrt(values.size)
    assert (a[1] - a[0]) / 2 == pytest.approx(half, rel=0.1)


def test_return_summary_fields():
    s = return_summary(np.array([1.0, 2.0, 3.0, 10.0]), np.random.default_rng(0))
    assert s["mean"] == 4.0 and s["median"] == 2.5 and s["min"] == 1.0 and s["max"] == 10.0
    assert s["std"] == pytest.approx(np.std([1, 2, 3, 10], ddof=1))
    assert s["ci95_low"] <= s["mean"] <= s["ci95_high"]


def test_two_players_three_to_one_is_log10_3_times_400():
    r = fit_bradley_terry([PairResult("a", "random", 75, 0, 25)], anchor="random", prior_games=0)
    elo = dict(zip(r.players, r.elo, strict=True))
    assert elo["random"] == 0.0
    assert elo["a"] == pytest.approx(400 * math.log10(3), abs=1e-6)
    # Draws count half: 50 wins, 50 draws, 0 losses is a 75% score too.
    r2 = fit_bradley_terry([PairResult("a", "random", 50, 50, 0)], anchor="random", prior_games=0)
    assert r2.elo[r2.players.index("a")] == pytest.approx(elo["a"], abs=1e-6)


def test_ratings_recover_known_strengths():
    rng = np.random.default_rng(0)
    true = {"random": 0.0, "b": 150.0, "c": 400.0, "d": 700.0}
    names = list(true)
    results = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            p = expected_score(true[a], true[b])
            wins = int(rng.binomial(2000, p))
            results.append(PairResult(a, b, wins, 0, 2000 - wins))
    r = fit_bradley_terry(results, anchor="random")
    for name, elo, se in zip(r.players, r.elo, r.stderr, strict=True):
        assert abs(elo - true[name]) < max(3 * se, 1e-9) + 5, (name, elo, se)
    assert r.stderr[r.players.index("random")] == 0.0
    assert np.all(np.diff([r.elo[r.players.index(n)] for n in names]) > 0)


def test_a_perfect_record_stays_finite():
    r = fit_bradley_terry(
        [PairResult("strong", "random", 40, 0, 0), PairResult("strong", "mid", 20, 20, 0)],
        anchor="random",
    )
    assert np.all(np.isfinite(r.elo)) and r.elo[r.players.index("strong")] > 300


def test_unknown_anchor_is_an_error():
    with pytest.raises(ValueError, match="anchor"):
        fit_bradley_terry([PairResult("a", "b", 1, 0, 1)], anchor="random")


def test_elo_scale():
    assert ELO_PER_NAT == pytest.approx(173.7178, abs=1e-4)
    assert expected_score(400, 0) == pytest.approx(10 / 11)
