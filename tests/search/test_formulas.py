"""Golden values of the search formulas (FIDELITY 8.3, 8.6-8.9), noise and the acting helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from muzero.search.acting import sample_action, visit_policy
from muzero.search.minmax import initial_bounds, minmax_normalize
from muzero.search.noise import add_dirichlet_noise, dirichlet_over_legal
from muzero.search.puct import puct_coefficient, puct_exploration, puct_score
from muzero.search.qtransforms import mixed_value, sigma_completed_q
from muzero.search.seq_halving import considered_visit_sequence, considered_visit_table
from muzero.search.tree import backup, expand_node, init_root, make_tree, sign_discount

# --- 8.3 pUCT coefficient -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("parent_visits", "expected"),
    [(0, 1.250051), (1, 1.250102), (50, 1.252592), (800, 1.289950)],
)
def test_puct_coefficient_golden(parent_visits: int, expected: float) -> None:
    assert puct_coefficient(float(parent_visits), 1.25, 19652.0) == pytest.approx(
        expected, abs=1e-6
    )


def test_puct_prior_term_is_zero_without_parent_visits() -> None:
    # The pc1/pc2 quirk (FIDELITY 3.11): with N_parent = 0 only Q matters.
    assert puct_exploration(0.0, 1.25, 19652.0) == 0.0
    assert puct_score(0.3, 0.9, 0.0, puct_exploration(0.0, 1.25, 19652.0)) == 0.3


def test_puct_score_formula() -> None:
    n_parent, n_child, prior, q_bar = 10.0, 3.0, 0.2, 0.4
    expected = q_bar + prior * math.sqrt(n_parent) / (1 + n_child) * (
        1.25 + math.log((n_parent + 19652 + 1) / 19652)
    )
    got = puct_score(q_bar, prior, n_child, puct_exploration(n_parent, 1.25, 19652.0))
    assert got == pytest.approx(expected, rel=1e-12)


# --- 8.6 min-max ----------------------------------------------------------------------------------


def test_minmax_unchanged_while_range_empty() -> None:
    lo, hi = initial_bounds(None)
    assert minmax_normalize(0.7, lo, hi) == 0.7
    assert minmax_normalize(-3.0, 2.0, 2.0) == -3.0  # max == min: still unchanged


def test_minmax_known_bounds() -> None:
    lo, hi = initial_bounds((-1.0, 1.0))
    assert minmax_normalize(0.0, lo, hi) == 0.5
    assert minmax_normalize(1.0, lo, hi) == 1.0
    assert minmax_normalize(-1.0, lo, hi) == 0.0
    assert minmax_normalize(0.5, 0.0, 2.0) == 0.25


# --- 8.7 backup on a two-ply hand tree ------------------------------------------------------------


@pytest.mark.parametrize("two_player", [False, True])
@pytest.mark.parametrize("discount", [1.0, 0.9])
@pytest.mark.parametrize("continuation", [(1.0, 1.0), (0.5, 0.25)])
def test_backup_two_ply(
    two_player: bool, discount: float, continuation: tuple[float, float]
) -> None:
    num_actions = 3
    v0, (a1, r1, v1), (a2, r2, v2) = 0.1, (2, 0.5, 0.3), (0, -0.25, 0.8)
    c1, c2 = continuation  # a termination head's 1 - P(end) on the edges into nodes 1 and 2
    sd = sign_discount(discount, two_player)
    assert sd == (-discount if two_player else discount)
    tree = make_tree(1, 2, num_actions, logprior=False)
    arrays = (
        tree.children_index, tree.children_visits, tree.children_q, tree.children_prior,
        tree.children_logprior, tree.node_visits, tree.node_value_sum, tree.node_reward,
        tree.node_continuation, tree.node_raw_value, tree.node_parent, tree.node_action,
    )  # fmt: skip
    prior = np.full((1, num_actions), 1.0 / num_actions)
    init_root(
        *arrays, tree.root_legal, tree.minmax, prior, prior, np.array([v0]),
        np.ones((1, num_actions), bool), np.inf, -np.inf, False,
    )  # fmt: skip
    logits = np.zeros((1, num_actions), np.float32)

    def grow(node: int, parent: int, action: int, reward: float, c: float, value: float) -> None:
        expand_node(0, node, parent, action, reward, c, value, logits, *arrays, False)
        backup(
            0, node, value, sd, tree.children_visits, tree.children_q, tree.node_visits,
            tree.node_value_sum, tree.node_reward, tree.node_continuation, tree.node_parent,
            tree.node_action, tree.minmax, True,
        )  # fmt: skip

    grow(1, 0, a1, r1, c1, v1)
    grow(2, 1, a2, r2, c2, v2)
    # G^k = sum_tau discount^tau r_{k+1+tau} + discount^(l-k) v^l, each term signed by who moved
    # and each discount times the edge's continuation.
    g1 = r2 + sd * c2 * v2  # the return node 1 sees from the leaf
    g0 = r1 + sd * c1 * g1
    if not two_player:
        assert g0 == pytest.approx(r1 + discount * c1 * r2 + discount**2 * c1 * c2 * v2)
    else:
        assert g0 == pytest.approx(r1 - discount * c1 * r2 + discount**2 * c1 * c2 * v2)
    assert list(tree.node_visits[0]) == [3, 2, 1]
    assert list(tree.node_continuation[0]) == [1.0, c1, c2]
    assert tree.node_value_sum[0, 2] == pytest.approx(v2)
    assert tree.node_value_sum[0, 1] == pytest.approx(v1 + g1)
    assert tree.node_value_sum[0, 0] == pytest.approx(v0 + (r1 + sd * c1 * v1) + g0)
    assert tree.children_q[0, 1, a2] == pytest.approx(r2 + sd * c2 * v2)
    assert tree.children_q[0, 0, a1] == pytest.approx(r1 + sd * c1 * (v1 + g1) / 2)
    assert tree.children_visits[0, 0, a1] == 2 and tree.children_visits[0, 1, a2] == 1
    # Min-max saw every edge Q on the paths: Q(0, a1), then Q(1, a2) and the updated Q(0, a1).
    seen = [r1 + sd * c1 * v1, r2 + sd * c2 * v2, r1 + sd * c1 * (v1 + g1) / 2]
    assert tree.minmax[0] == pytest.approx([min(seen), max(seen)])


# --- 8.8 Sequential Halving schedules -------------------------------------------------------------

SEQ_HALVING_GOLDEN = {
    # (m, n): expected sequence. (8, 24) is mctx's test; the others follow the G2 rule by hand.
    (8, 24): [0] * 8 + [1] * 4 + [2] * 4 + [3, 3, 4, 4, 5, 5, 6, 6],
    (8, 47): [0] * 8
    + [1] * 4
    + [2] * 4
    + [3] * 4
    + [v for v in range(4, 17) for _ in (0, 1)]
    + [17],
    (8, 13): [0] * 8 + [1] * 4 + [2],
    (7, 24): [0] * 7 + [1] * 3 + [2] * 3 + [3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8],
    (0, 16): list(range(16)),
    (1, 16): list(range(16)),
    (16, 50): [0] * 16
    + [1] * 8
    + [2] * 4
    + [3] * 4
    + [4] * 4
    + [v for v in range(5, 12) for _ in (0, 1)],
}


@pytest.mark.parametrize(("m", "n"), list(SEQ_HALVING_GOLDEN))
def test_sequential_halving_golden(m: int, n: int) -> None:
    expected = SEQ_HALVING_GOLDEN[(m, n)]
    assert len(expected) == n
    assert list(considered_visit_sequence(m, n)) == expected


def test_sequential_halving_table_rows() -> None:
    table = considered_visit_table(8, 24)
    assert table.shape == (9, 24) and table.dtype == np.int32
    for m in range(9):
        assert list(table[m]) == list(considered_visit_sequence(m, 24))


# --- 8.9 mixed value and sigma -------------------------------------------------------------------


def _softmax(logits: np.ndarray) -> np.ndarray:
    e = np.exp(logits - np.max(logits))
    return e / e.sum()


def test_mixed_value_golden() -> None:
    logits = np.array([-np.inf, -1.0, 2.0, -np.inf])
    q = 10.0 / 54.0 * np.array([20.0, 3.0, -1.0, 10.0])
    visits = np.array([0, 4, 4, 0])
    got = mixed_value(-0.8, q, visits, _softmax(logits))
    assert got == pytest.approx(-0.222271, abs=1e-6)
    prior = _softmax(logits)
    by_hand = (-0.8 + 8 * (prior[1] * q[1] + prior[2] * q[2]) / (prior[1] + prior[2])) / 9
    assert got == pytest.approx(by_hand, rel=1e-12)


def test_mixed_value_without_visits_is_the_network_value() -> None:
    prior = _softmax(np.array([-np.inf, -1.0, 2.0, -np.inf]))
    got = mixed_value(-0.8, np.zeros(4), np.zeros(4, int), prior)
    assert got == -0.8 and not math.isnan(got)


def test_mixed_value_with_underflowed_prior_is_finite() -> None:
    got = mixed_value(0.5, np.array([1.0, 2.0]), np.array([1, 1]), np.array([0.0, 0.0]))
    assert got == pytest.approx((0.5 + 2 * 1.5) / 3)


def test_sigma_completed_q() -> None:
    q = np.array([0.2, -0.4, 0.0, 0.9])
    visits = np.array([2, 1, 0, 0])
    prior = np.array([0.4, 0.3, 0.2, 0.1])
    v_mix = mixed_value(0.1, q, visits, prior)
    completed = np.array([0.2, -0.4, v_mix, v_mix])
    raw = sigma_completed_q(0.1, q, visits, prior, maxvisit_init=50, value_scale=1.0, rescale=False)
    assert raw == pytest.approx((50 + 2) * 1.0 * completed)
    scaled = sigma_completed_q(
        0.1, q, visits, prior, maxvisit_init=50, value_scale=0.1, rescale=True
    )
    rescaled = (completed - completed.min()) / (completed.max() - completed.min())
    assert scaled == pytest.approx((50 + 2) * 0.1 * rescaled)
    # With a legal mask the rescaling range ignores illegal actions.
    legal = np.array([True, True, True, False])
    masked = sigma_completed_q(
        0.1, q, visits, prior, maxvisit_init=50, value_scale=0.1, rescale=True, legal=legal
    )
    lo, hi = completed[:3].min(), completed[:3].max()
    assert masked[:3] == pytest.approx((50 + 2) * 0.1 * (completed[:3] - lo) / (hi - lo))


def test_sigma_constant_q_does_not_divide_by_zero() -> None:
    got = sigma_completed_q(
        0.3, np.zeros(3), np.zeros(3, int), np.full(3, 1 / 3), maxvisit_init=50, value_scale=0.1,
        rescale=True,
    )  # fmt: skip
    assert np.all(got == 0.0)


def test_sigma_rescale_epsilon_floors_the_range() -> None:
    # Q values 5e-8 apart: mctx's 1e-8 floor stretches them to the full sigma range; a floor of
    # 0.1 leaves them near 0. A range above the floor is unaffected.
    q = np.array([0.3, 0.3 + 3e-8, 0.3 - 2e-8])
    visits, prior = np.ones(3, int), np.full(3, 1 / 3)
    kw = dict(maxvisit_init=50, value_scale=0.1, rescale=True)
    assert sigma_completed_q(0.3, q, visits, prior, **kw) == pytest.approx([2.04, 5.1, 0.0])
    floored = sigma_completed_q(0.3, q, visits, prior, rescale_epsilon=0.1, **kw)
    assert floored == pytest.approx((50 + 1) * 0.1 * (q - q.min()) / 0.1)
    assert floored.max() < 1e-5
    wide = np.array([0.0, 0.5, 0.2])
    assert sigma_completed_q(0.3, wide, visits, prior, rescale_epsilon=0.1, **kw) == pytest.approx(
        5.1 * wide / 0.5
    )


# --- noise and acting ----------------------------------------------------------------------------


def test_dirichlet_over_legal() -> None:
    rng = np.random.default_rng(0)
    legal = np.array([[True, False, True, True], [False, True, False, False]] * 500)
    noise = dirichlet_over_legal(rng, legal, 0.3)
    assert np.all(noise[~legal] == 0.0)
    assert np.allclose(noise.sum(axis=1), 1.0)
    assert np.all(noise[1::2, 1] == 1.0)
    assert np.allclose(noise[0::2][:, [0, 2, 3]].mean(axis=0), 1 / 3, atol=0.05)
    prior = np.where(legal, 1.0 / legal.sum(axis=1, keepdims=True), 0.0)
    mixed = add_dirichlet_noise(prior, legal, rng, 0.3, 0.25)
    assert np.allclose(mixed.sum(axis=1), 1.0) and np.all(mixed[~legal] == 0.0)


def test_dirichlet_tiny_alpha_stays_a_distribution() -> None:
    legal = np.ones((200, 5), bool)
    noise = dirichlet_over_legal(np.random.default_rng(1), legal, 1e-4)
    assert np.all(np.isfinite(noise)) and np.allclose(noise.sum(axis=1), 1.0)


def test_visit_policy() -> None:
    policy = visit_policy(np.array([[0, 3, 1], [5, 0, 0]]))
    assert policy.dtype == np.float32
    assert np.allclose(policy, [[0, 0.75, 0.25], [1, 0, 0]])


def test_greedy_action_ties_to_lowest_index() -> None:
    visits = np.array([[0, 4, 4, 1], [2, 2, 2, 2]])
    action = sample_action(visits, 0.0, np.random.default_rng(0))
    assert action.dtype == np.int64 and list(action) == [1, 0]


def test_sampled_action_follows_powered_visits() -> None:
    rng = np.random.default_rng(0)
    visits = np.tile(np.array([[0, 1, 3, 0]]), (20000, 1))
    freq = np.bincount(sample_action(visits, 1.0, rng), minlength=4) / 20000
    assert freq[0] == 0 and freq[3] == 0
    assert freq[2] == pytest.approx(0.75, abs=0.02)
    freq_half = np.bincount(sample_action(visits, 0.5, rng), minlength=4) / 20000
    assert freq_half[2] == pytest.approx(9 / 10, abs=0.02)  # N^2: 9 against 1


def test_per_root_temperature() -> None:
    rng = np.random.default_rng(0)
    visits = np.tile(np.array([[1, 2, 1]]), (1000, 1))
    temps = np.where(np.arange(1000) % 2 == 0, 0.0, 1.0)
    action = sample_action(visits, temps, rng)
    assert np.all(action[0::2] == 1)
    assert len(set(action[1::2].tolist())) == 3
    with pytest.raises(ValueError):
        sample_action(visits, -1.0, rng)


# --- a learned continuation (termination head) in the whole search --------------------------------


@pytest.mark.parametrize("algorithm", ["puct", "gumbel"])
def test_search_scales_each_child_by_its_continuation(algorithm: str) -> None:
    from muzero.config import SearchConfig
    from muzero.search import RecurrentInference, RootInference, search

    batch, num_actions, discount = 2, 3, 0.9
    # Every state is worth 1 and no step pays; action 0 ends the episode with certainty,
    # action 1 half the time, action 2 never.
    ends = np.array([1.0, 0.5, 0.0])

    def recurrent_fn(parent, action, new_node):
        return RecurrentInference(
            reward=np.zeros(batch, np.float32),
            value=np.ones(batch, np.float32),
            prior_logits=np.zeros((batch, num_actions), np.float32),
            continuation=(1.0 - ends[action]).astype(np.float32),
        )

    root = RootInference(np.ones(batch, np.float32), np.zeros((batch, num_actions), np.float32))
    config = SearchConfig(algorithm=algorithm, num_simulations=3, max_num_considered_actions=3)
    result = search(
        root, recurrent_fn, np.ones((batch, num_actions), bool), config, discount=discount,
        two_player=False, rng=np.random.default_rng(0), add_noise=False,
    )  # fmt: skip
    # A child searched once holds the leaf's value: Q = r + discount * c * v.
    once = result.visit_counts == 1
    expected = np.broadcast_to(discount * (1.0 - ends), once.shape)
    np.testing.assert_allclose(result.q_values[once], expected[once], rtol=1e-6)
    assert once[:, 0].all()  # the dead end is worth nothing, so it is never searched twice
