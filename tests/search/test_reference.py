"""The batched engine against plain per-node reference searches, plus property tests.

The references below are written straight from the papers' formulas with Python objects and no
arrays: slow and obvious. On deterministic models (random tables keyed by the action path) the
engine must reproduce their visit counts exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from muzero.config import SearchConfig
from muzero.search import (
    RecurrentInference,
    RootInference,
    gumbel_search,
    puct_search,
    search,
)
from muzero.search.seq_halving import considered_visit_sequence


def softmax(logits: list[float], allowed: list[bool] | None = None) -> list[float]:
    """Softmax over the allowed entries, 0 elsewhere."""
    allowed = allowed or [True] * len(logits)
    top = max(x for x, ok in zip(logits, allowed, strict=True) if ok)
    exps = [math.exp(x - top) if ok else 0.0 for x, ok in zip(logits, allowed, strict=True)]
    total = sum(exps)
    return [e / total for e in exps]


@dataclass
class Node:
    reward: float
    raw_value: float
    logits: list[float]
    prior: list[float]
    children: dict[int, Node] = field(default_factory=dict)
    visit_count: int = 0
    value_sum: float = 0.0

    def value(self) -> float:
        return self.value_sum / self.visit_count


class PathModel:
    """A deterministic model whose outputs are a fixed random function of the action path."""

    def __init__(self, seed: int, num_actions: int, reward_scale: float = 1.0) -> None:
        self.seed = seed
        self.num_actions = num_actions
        self.reward_scale = reward_scale
        self._cache: dict[tuple[int, ...], tuple[float, float, list[float]]] = {}

    def __call__(self, path: tuple[int, ...]) -> tuple[float, float, list[float]]:
        """(reward, value, logits) after taking `path` from the root, all float32-representable."""
        if path not in self._cache:
            rng = np.random.default_rng([self.seed, len(path), *(a + 1000 for a in path)])
            reward = np.float32(rng.normal() * self.reward_scale)
            value = np.float32(rng.uniform(-1.0, 1.0))
            logits = (rng.normal(size=self.num_actions) * 1.5).astype(np.float32)
            self._cache[path] = (float(reward), float(value), [float(x) for x in logits])
        return self._cache[path]

    def root_inference(self, batch: int) -> RootInference:
        """Root outputs of B independent roots; root b is keyed by the path (-1 - b,)."""
        outs = [self((-1 - b,)) for b in range(batch)]
        return RootInference(
            value=np.array([o[1] for o in outs], np.float32),
            prior_logits=np.array([o[2] for o in outs], np.float32),
        )

    def engine_fn(self, batch: int):
        """A recurrent_fn for the batched engine that keeps each node's path as its hidden state."""
        paths: list[dict[int, tuple[int, ...]]] = [{0: (-1 - b,)} for b in range(batch)]

        def recurrent_fn(
            parent: np.ndarray, action: np.ndarray, new_node: int
        ) -> RecurrentInference:
            outs = []
            for b in range(batch):
                path = paths[b][int(parent[b])] + (int(action[b]),)
                paths[b][new_node] = path
                outs.append(self(path))
            return RecurrentInference(
                reward=np.array([o[0] for o in outs], np.float32),
                value=np.array([o[1] for o in outs], np.float32),
                prior_logits=np.array([o[2] for o in outs], np.float32),
            )

        return recurrent_fn


def _expand(model: PathModel, path: tuple[int, ...]) -> Node:
    reward, value, logits = model(path)
    return Node(reward, value, logits, softmax(logits))


def _root(model: PathModel, b: int, legal: list[bool]) -> tuple[Node, tuple[int, ...]]:
    path = (-1 - b,)
    _, value, logits = model(path)
    node = Node(0.0, value, logits, softmax(logits, legal))
    # The root's own value is backed up first: it starts at N = 1.
    node.visit_count, node.value_sum = 1, value
    return node, path


def _backup(search_path: list[Node], value: float, sd: float, stats: list[float] | None) -> None:
    # Leaf -> root: add the return, then G <- r + sd * G. Min-max sees each edge's new Q.
    for i in range(len(search_path) - 1, -1, -1):
        node = search_path[i]
        node.value_sum += value
        node.visit_count += 1
        if i > 0 and stats is not None:
            q = node.reward + sd * node.value()
            stats[0], stats[1] = min(stats[0], q), max(stats[1], q)
        value = node.reward + sd * value


def reference_puct(
    model: PathModel,
    b: int,
    legal: list[bool],
    num_simulations: int,
    discount: float,
    two_player: bool,
    known_bounds: tuple[float, float] | None = None,
    c1: float = 1.25,
    c2: float = 19652.0,
    unvisited_parent: bool = False,
) -> list[int]:
    """Root visit counts of MuZero's search (App. B, pc2 ucb_score) from root b.

    With `unvisited_parent` an unvisited child is valued at its parent's mean value (EZ, LZ).
    """
    sd = -discount if two_player else discount
    root, root_path = _root(model, b, legal)
    stats = list(known_bounds) if known_bounds else [math.inf, -math.inf]

    def normalize(q: float) -> float:
        return (q - stats[0]) / (stats[1] - stats[0]) if stats[1] > stats[0] else q

    def ucb(parent: Node, action: int) -> float:
        child = parent.children.get(action)
        n = child.visit_count if child else 0
        c = c1 + math.log((parent.visit_count + c2 + 1) / c2)
        prior_term = parent.prior[action] * math.sqrt(parent.visit_count) / (1 + n) * c
        if child:
            value_term = normalize(child.reward + sd * child.value())
        else:
            value_term = normalize(parent.value()) if unvisited_parent else 0.0
        return value_term + prior_term

    for _ in range(num_simulations):
        node, path, search_path = root, root_path, [root]
        while True:
            actions = [a for a in range(model.num_actions) if node is not root or legal[a]]
            scores = [ucb(node, a) for a in actions]
            action = actions[scores.index(max(scores))]  # first maximum: lowest index
            path = path + (action,)
            if action not in node.children:
                child = _expand(model, path)
                node.children[action] = child
                search_path.append(child)
                break
            node = node.children[action]
            search_path.append(node)
        _backup(search_path, child.raw_value, sd, stats)
    return [root.children[a].visit_count if a in root.children else 0 for a in range(len(legal))]


def _completed_sigma(
    node: Node,
    sd: float,
    legal: list[bool] | None,
    maxvisit_init: float,
    value_scale: float,
    epsilon: float = 1e-8,
) -> list[float]:
    """sigma(completedQ) per G4/G5 with min-max rescaling (mctx defaults)."""
    num_actions = len(node.prior)
    visits = [node.children[a].visit_count if a in node.children else 0 for a in range(num_actions)]
    q = [
        node.children[a].reward + sd * node.children[a].value() if visits[a] else 0.0
        for a in range(num_actions)
    ]
    total = sum(visits)
    if total == 0:
        v_mix = node.raw_value
    else:
        weights = [max(node.prior[a], np.finfo(np.float64).tiny) for a in range(num_actions)]
        visited = [a for a in range(num_actions) if visits[a]]
        weighted = sum(weights[a] * q[a] for a in visited) / sum(weights[a] for a in visited)
        v_mix = (node.raw_value + total * weighted) / (1 + total)
    completed = [q[a] if visits[a] else v_mix for a in range(num_actions)]
    counted = [completed[a] for a in range(num_actions) if legal is None or legal[a]]
    lo, hi = min(counted), max(counted)
    rescaled = [(c - lo) / max(hi - lo, epsilon) for c in completed]
    return [(maxvisit_init + max(visits)) * value_scale * r for r in rescaled]


def reference_gumbel(
    model: PathModel,
    b: int,
    legal: list[bool],
    num_simulations: int,
    discount: float,
    two_player: bool,
    gumbel: list[float],
    max_num_considered: int = 16,
    maxvisit_init: float = 50.0,
    value_scale: float = 0.1,
    epsilon: float = 1e-8,
) -> tuple[list[int], list[float], int]:
    """(root visits, improved policy, action) of Gumbel MuZero (G1-G7) from root b."""
    sd = -discount if two_player else discount
    root, root_path = _root(model, b, legal)
    num_actions = len(legal)
    log_prior = [math.log(p) if p > 0 else -math.inf for p in root.prior]
    m = min(max_num_considered, sum(legal))
    schedule = considered_visit_sequence(m, num_simulations)

    def visits_of(node: Node) -> list[int]:
        return [
            node.children[a].visit_count if a in node.children else 0 for a in range(num_actions)
        ]

    for k in range(num_simulations):
        sigma = _completed_sigma(root, sd, legal, maxvisit_init, value_scale, epsilon)
        visits = visits_of(root)
        candidates = [a for a in range(num_actions) if legal[a] and visits[a] == schedule[k]]
        scores = [gumbel[a] + log_prior[a] + sigma[a] for a in candidates]
        action = candidates[scores.index(max(scores))]
        node, path, search_path = root, root_path + (action,), [root]
        while action in node.children:
            node = node.children[action]
            search_path.append(node)
            sigma = _completed_sigma(node, sd, None, maxvisit_init, value_scale, epsilon)
            improved = softmax([node.logits[a] + sigma[a] for a in range(num_actions)])
            visits = visits_of(node)
            scores = [improved[a] - visits[a] / (1 + sum(visits)) for a in range(num_actions)]
            action = scores.index(max(scores))
            path = path + (action,)
        child = _expand(model, path)
        node.children[action] = child
        search_path.append(child)
        _backup(search_path, child.raw_value, sd, None)

    visits = visits_of(root)
    sigma = _completed_sigma(root, sd, legal, maxvisit_init, value_scale, epsilon)
    improved = softmax(
        [log_prior[a] + sigma[a] if legal[a] else 0.0 for a in range(num_actions)], legal
    )
    most = max(visits[a] for a in range(num_actions) if legal[a])
    best = [a for a in range(num_actions) if legal[a] and visits[a] == most]
    scores = [gumbel[a] + log_prior[a] + sigma[a] for a in best]
    return visits, improved, best[scores.index(max(scores))]


# --------------------------------------------------------------------------------------------------
# The batched engine against the references.


def random_legal(rng: np.random.Generator, batch: int, num_actions: int) -> np.ndarray:
    """[B, A] bool with at least one legal action per row."""
    legal = rng.random((batch, num_actions)) < 0.7
    legal[np.arange(batch), rng.integers(num_actions, size=batch)] = True
    return legal


CASES = [
    # (two_player, discount, known_bounds)
    (False, 1.0, None),
    (False, 0.9, None),
    (True, 1.0, None),
    (True, 0.9, None),
    (True, 1.0, (-1.0, 1.0)),
    (False, 0.997, (-2.0, 3.0)),
]


@pytest.mark.parametrize("unvisited", ["minimum", "parent"])
@pytest.mark.parametrize(("two_player", "discount", "known_bounds"), CASES)
def test_puct_matches_reference(
    two_player: bool, discount: float, known_bounds: tuple[float, float] | None, unvisited: str
) -> None:
    batch, num_simulations = 6, 40
    bounds = (
        {}
        if known_bounds is None
        else dict(known_bounds_min=known_bounds[0], known_bounds_max=known_bounds[1])
    )
    config = SearchConfig(num_simulations=num_simulations, unvisited_value=unvisited, **bounds)
    for seed in range(8):
        num_actions = 2 + seed % 5
        model = PathModel(seed, num_actions, reward_scale=0.0 if two_player and seed % 2 else 1.0)
        legal = random_legal(np.random.default_rng(seed), batch, num_actions)
        result = puct_search(
            model.root_inference(batch), model.engine_fn(batch), legal, config,
            discount=discount, two_player=two_player, rng=np.random.default_rng(0),
            add_noise=False,
        )  # fmt: skip
        for b in range(batch):
            expected = reference_puct(
                model,
                b,
                legal[b].tolist(),
                num_simulations,
                discount,
                two_player,
                known_bounds,
                unvisited_parent=unvisited == "parent",
            )
            assert result.visit_counts[b].tolist() == expected, (seed, b)


@pytest.mark.parametrize(("two_player", "discount"), [(False, 1.0), (False, 0.9), (True, 1.0)])
@pytest.mark.parametrize("noise", [False, True])
@pytest.mark.parametrize("epsilon", [1e-8, 0.5])
def test_gumbel_matches_reference(
    two_player: bool, discount: float, noise: bool, epsilon: float
) -> None:
    batch, num_simulations = 5, 30
    for seed in range(6):
        num_actions = 2 + seed % 6
        config = SearchConfig(
            algorithm="gumbel", num_simulations=num_simulations, max_num_considered_actions=4,
            rescale_epsilon=epsilon,
        )  # fmt: skip
        model = PathModel(seed, num_actions)
        legal = random_legal(np.random.default_rng(seed), batch, num_actions)
        result = gumbel_search(
            model.root_inference(batch), model.engine_fn(batch), legal, config,
            discount=discount, two_player=two_player, rng=np.random.default_rng(seed),
            add_noise=noise,
        )  # fmt: skip
        # The engine's first draw from rng is the noise: scale * Gumbel(0, 1) of shape [B, A].
        gumbel = np.random.default_rng(seed).gumbel(size=(batch, num_actions)) * noise
        for b in range(batch):
            visits, improved, action = reference_gumbel(
                model, b, legal[b].tolist(), num_simulations, discount, two_player,
                gumbel[b].tolist(), max_num_considered=4, epsilon=epsilon,
            )  # fmt: skip
            assert result.visit_counts[b].tolist() == visits, (seed, b)
            assert result.policy_target[b] == pytest.approx(improved, abs=1e-6)
            assert result.action[b] == action


def test_roots_are_independent_of_their_batch() -> None:
    batch, num_actions = 4, 5
    model = PathModel(3, num_actions)
    legal = random_legal(np.random.default_rng(3), batch, num_actions)
    for algorithm in ("puct", "gumbel"):
        config = SearchConfig(algorithm=algorithm, num_simulations=25)
        together = search(
            model.root_inference(batch), model.engine_fn(batch), legal, config, discount=0.95,
            two_player=True, rng=np.random.default_rng(0), add_noise=False, temperature=0.0,
        )  # fmt: skip
        for b in range(batch):
            full = model.root_inference(batch)
            alone_root = RootInference(full.value[b : b + 1], full.prior_logits[b : b + 1])
            inner = model.engine_fn(batch)

            def one_root(parent, action, new_node, b=b, inner=inner):
                # Route the single root through the batch-wide model under root b's key.
                parents = np.zeros(batch, np.int64)
                actions = np.zeros(batch, np.int64)
                parents[b], actions[b] = parent[0], action[0]
                out = inner(parents, actions, new_node)
                return RecurrentInference(
                    out.reward[b : b + 1], out.value[b : b + 1], out.prior_logits[b : b + 1]
                )

            alone = search(
                alone_root, one_root, legal[b : b + 1], config, discount=0.95, two_player=True,
                rng=np.random.default_rng(0), add_noise=False, temperature=0.0,
            )  # fmt: skip
            assert alone.visit_counts[0].tolist() == together.visit_counts[b].tolist()
            assert alone.action[0] == together.action[b]
            assert alone.root_value[0] == together.root_value[b]


def test_root_value_and_q_values() -> None:
    batch, num_actions, num_simulations = 3, 4, 20
    model = PathModel(7, num_actions)
    legal = np.ones((batch, num_actions), bool)
    legal[0, 1] = False
    result = puct_search(
        model.root_inference(batch), model.engine_fn(batch), legal,
        SearchConfig(num_simulations=num_simulations), discount=0.9, two_player=False,
        rng=np.random.default_rng(0), add_noise=False,
    )  # fmt: skip
    root_values = model.root_inference(batch).value
    for b in range(batch):
        visits = result.visit_counts[b]
        assert np.all(result.q_values[b][visits == 0] == 0.0)
        # The root's N = 1 + S returns: its own value and one per simulation; each simulation's
        # return is the Q of the child it went through, so the mean is a visit-weighted Q average.
        mean = (root_values[b] + np.sum(visits * result.q_values[b])) / (1 + num_simulations)
        assert result.root_value[b] == pytest.approx(mean, rel=1e-5, abs=1e-6)
    # f's own root value comes back unchanged, for the "network" value bootstrap (FIDELITY G9).
    np.testing.assert_array_equal(result.network_value, root_values.astype(np.float32))
    assert result.network_value.dtype == np.float32
    gumbel = gumbel_search(
        model.root_inference(batch), model.engine_fn(batch), legal,
        SearchConfig(algorithm="gumbel", num_simulations=num_simulations), discount=0.9,
        two_player=False, rng=np.random.default_rng(0),
    )  # fmt: skip
    np.testing.assert_array_equal(gumbel.network_value, root_values.astype(np.float32))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    batch=st.integers(1, 5),
    num_actions=st.integers(1, 7),
    num_simulations=st.integers(1, 30),
    algorithm=st.sampled_from(["puct", "gumbel"]),
    two_player=st.booleans(),
    add_noise=st.booleans(),
    temperature=st.sampled_from([0.0, 0.5, 1.0]),
    max_considered=st.integers(1, 8),
)
def test_search_invariants(
    seed: int,
    batch: int,
    num_actions: int,
    num_simulations: int,
    algorithm: str,
    two_player: bool,
    add_noise: bool,
    temperature: float,
    max_considered: int,
) -> None:
    rng = np.random.default_rng(seed)
    model = PathModel(seed, num_actions)
    legal = random_legal(rng, batch, num_actions)
    config = SearchConfig(
        algorithm=algorithm, num_simulations=num_simulations,
        max_num_considered_actions=max_considered,
    )  # fmt: skip
    result = search(
        model.root_inference(batch), model.engine_fn(batch), legal, config, discount=0.97,
        two_player=two_player, rng=rng, temperature=temperature, add_noise=add_noise,
    )  # fmt: skip
    assert result.visit_counts.shape == (batch, num_actions)
    assert result.visit_counts.dtype == np.int32
    assert np.all(result.visit_counts.sum(axis=1) == num_simulations)
    assert np.all(result.visit_counts[~legal] == 0)
    assert np.all(result.policy_target[~legal] == 0.0)
    assert np.allclose(result.policy_target.sum(axis=1), 1.0, atol=1e-5)
    assert np.all(result.policy_target >= 0.0)
    assert result.action.dtype == np.int64
    assert np.all(legal[np.arange(batch), result.action])
    assert np.all(result.q_values[result.visit_counts == 0] == 0.0)
    assert np.all(np.isfinite(result.root_value))
    if algorithm == "puct":
        assert np.allclose(result.policy_target, result.visit_counts / num_simulations)
    if temperature == 0.0 and algorithm == "puct":
        assert np.all(result.action == np.argmax(result.visit_counts, axis=1))
    if algorithm == "gumbel":
        # The final action is always among the most visited (G3).
        most = result.visit_counts.max(axis=1)
        assert np.all(result.visit_counts[np.arange(batch), result.action] == most)


def test_search_rejects_bad_input() -> None:
    model = PathModel(0, 3)
    config = SearchConfig(num_simulations=4)
    root = model.root_inference(2)
    with pytest.raises(ValueError, match="legal"):
        search(root, model.engine_fn(2), np.array([[True, False, False], [False] * 3]), config,
               discount=1.0, two_player=False, rng=np.random.default_rng(0))  # fmt: skip
    with pytest.raises(ValueError, match="shapes"):
        search(root, model.engine_fn(2), np.ones((2, 4), bool), config, discount=1.0,
               two_player=False, rng=np.random.default_rng(0))  # fmt: skip
    with pytest.raises(ValueError, match="algorithm"):
        object.__setattr__(config, "algorithm", "alphabeta")
        search(root, model.engine_fn(2), np.ones((2, 3), bool), config, discount=1.0,
               two_player=False, rng=np.random.default_rng(0))  # fmt: skip


@pytest.mark.parametrize("temperature", [1.0, 0.5, 0.25])
def test_gumbel_temperature_samples_the_sharpened_prior(temperature: float) -> None:
    """With equal Q and one visit per action, the acted move ~ softmax(log pi / T)."""
    batch, num_actions = 20_000, 3
    prior = np.array([0.6, 0.3, 0.1])
    root = RootInference(
        value=np.zeros(batch, np.float32),
        prior_logits=np.tile(np.log(prior), (batch, 1)).astype(np.float32),
    )

    def flat(parent: np.ndarray, action: np.ndarray, node: int) -> RecurrentInference:
        zeros = np.zeros(batch, np.float32)
        return RecurrentInference(zeros, zeros, np.zeros((batch, num_actions), np.float32))

    config = SearchConfig(algorithm="gumbel", num_simulations=3, max_num_considered_actions=3)
    result = gumbel_search(
        root, flat, np.ones((batch, num_actions), bool), config, discount=1.0, two_player=False,
        rng=np.random.default_rng(0), temperature=temperature,
    )  # fmt: skip
    assert np.all(result.visit_counts == 1)
    expected = prior ** (1 / temperature) / np.sum(prior ** (1 / temperature))
    frequency = np.bincount(result.action, minlength=num_actions) / batch
    # 4 binomial standard errors at 20k draws is at most 0.014.
    np.testing.assert_allclose(frequency, expected, atol=0.014)


def test_gumbel_top_k_picks_the_first_actions() -> None:
    # With n = m every considered action gets exactly one visit: the top m of g + logits (G1).
    num_actions, m = 7, 3
    model = PathModel(11, num_actions)
    root = model.root_inference(1)
    config = SearchConfig(algorithm="gumbel", num_simulations=m, max_num_considered_actions=m)
    result = gumbel_search(
        root, model.engine_fn(1), np.ones((1, num_actions), bool), config, discount=1.0,
        two_player=False, rng=np.random.default_rng(5),
    )  # fmt: skip
    gumbel = np.random.default_rng(5).gumbel(size=(1, num_actions))
    top = np.argsort(-(gumbel[0] + root.prior_logits[0]))[:m]
    assert sorted(np.flatnonzero(result.visit_counts[0]).tolist()) == sorted(top.tolist())
    assert result.visit_counts[0].max() == 1


@pytest.mark.parametrize("algorithm", ["puct", "gumbel"])
def test_search_is_reproducible(algorithm: str) -> None:
    model = PathModel(2, 5)
    legal = random_legal(np.random.default_rng(2), 3, 5)
    config = SearchConfig(algorithm=algorithm, num_simulations=20)
    results = [
        search(
            model.root_inference(3),
            model.engine_fn(3),
            legal,
            config,
            discount=0.9,
            two_player=False,
            rng=np.random.default_rng(9),
        )  # fmt: skip
        for _ in range(2)
    ]
    for field_name in ("visit_counts", "root_value", "q_values", "policy_target", "action"):
        assert np.array_equal(getattr(results[0], field_name), getattr(results[1], field_name))
