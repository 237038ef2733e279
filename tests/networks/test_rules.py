"""The search over the true rules (AlphaZero mode): tactics with an untrained network, terminal
nodes, illegal interior moves, and the one function that picks the searcher from the config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import games
from muzero.config import ConfigError, load_config
from muzero.environment import build_network, make_search
from muzero.networks.inference import NetworkSearch
from muzero.networks.rules import ILLEGAL_REWARD, RulesSearch

CONFIGS = Path(__file__).parents[2] / "configs"
# Tic-tac-toe actions are squares, numbered down the columns: 0 3 6 / 1 4 7 / 2 5 8.
TICTACTOE_WIN = [0, 1, 3, 4]  # x holds 0 and 3 and wins at 6 (o threatens 7)
TICTACTOE_BLOCK = [0, 4, 8, 1]  # x has no win; o threatens 7 down the middle column
CONNECT_FOUR_WIN = [0, 6, 0, 6, 0, 5]  # x has three in column 0 and wins there
CONNECT_FOUR_BLOCK = [0, 6, 0, 6, 0]  # o must block column 0


def rules_search(name: str, seed: int, *sets: str) -> RulesSearch:
    """The AlphaZero config's search with an untrained network (initialised from `seed`)."""
    config = load_config(CONFIGS / f"{name}_alphazero.toml", [f"seed={seed}", *sets])
    torch.manual_seed(seed)
    network, _ = build_network(config)
    search = make_search(config, network)
    assert isinstance(search, RulesSearch)
    return search


def position(name: str, history: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """(observation [1, ...], legal mask [1, A]) after `history`."""
    game = games.make(name, 1)
    for action in history:
        game.step(np.array([action]))
    return game.observation(), game.legal_mask()


def greedy(search: NetworkSearch, name: str, history: list[int], simulations: int):
    observation, legal = position(name, history)
    return search.run(
        observation, legal, np.random.default_rng(0), temperature=0.0, add_noise=False,
        num_simulations=simulations,
    )  # fmt: skip


@pytest.mark.parametrize("algorithm", ["puct", "gumbel"])
@pytest.mark.parametrize(
    ("name", "history", "win"),
    [("tictactoe", TICTACTOE_WIN, 6), ("connect_four", CONNECT_FOUR_WIN, 0)],
)
def test_rules_search_finds_a_win_in_one(name, history, win, algorithm):
    """The winning move's Q is the real reward, exactly 1: the rules ended the game there, so no
    value of the untrained network enters it. Over g the same network sees no such thing."""
    for seed in range(3):
        search = rules_search(name, seed, f"search.algorithm={algorithm}")
        result = greedy(search, name, history, 16)
        assert result.action[0] == win, result.visit_counts
        assert result.q_values[0, win] == 1.0
    learned = NetworkSearch(search.network, search.config, 1.0, two_player=True)
    assert greedy(learned, name, history, 16).q_values[0, win] != 1.0


@pytest.mark.parametrize(
    ("name", "history", "block", "simulations"),
    [("tictactoe", TICTACTOE_BLOCK, 7, 128), ("connect_four", CONNECT_FOUR_BLOCK, 0, 256)],
)
def test_rules_search_blocks_a_loss_in_one(name, history, block, simulations):
    """Every other move lets the opponent win at once; the search must find each refutation
    (one of 4 replies in tic-tac-toe, of 7 in connect four, under the flat prior of an untrained
    network), hence
    budgets well above a win's. Each refuted move's Q is below the block's."""
    for seed in range(3):
        result = greedy(rules_search(name, seed), name, history, simulations)
        assert result.action[0] == block, result.visit_counts
        q = result.q_values[0]
        others = (result.visit_counts[0] > 0) & (np.arange(len(q)) != block)
        assert q[others].max() < q[block]


def test_terminal_nodes_are_never_evaluated_nor_played_on(monkeypatch):
    """Each revisit of the won game attaches a node below it that repeats its position and is
    terminal too; the network evaluated exactly the root and the live nodes, none of them a
    finished game."""
    search = rules_search("tictactoe", 0)
    expansions: list[tuple[int, int]] = []
    expand = search._expand

    def recording_expand(parent: np.ndarray, action: np.ndarray, new_node: int):
        expansions.append((int(parent[0]), new_node))
        return expand(parent, action, new_node)

    evaluated: list[np.ndarray] = []
    network = search.model()
    evaluate = network.initial_inference

    def recording_evaluate(observation: torch.Tensor):
        evaluated.append(observation.numpy().copy())
        return evaluate(observation)

    monkeypatch.setattr(search, "_expand", recording_expand)
    monkeypatch.setattr(network, "initial_inference", recording_evaluate)
    result = greedy(search, "tictactoe", TICTACTOE_WIN, 32)
    assert result.q_values[0, 6] == 1.0 and result.visit_counts[0, 6] > 1
    states, terminal = search.node_states[0], search.node_terminal[0]
    below = [(parent, node) for parent, node in expansions if terminal[parent]]
    assert below, "the search never came back to a finished game"
    for parent, node in below:
        assert terminal[node] and np.array_equal(states[node], states[parent])
    seen = np.concatenate(evaluated)
    assert len(seen) == 1 + int((~terminal[1:]).sum())
    checker = games.make("tictactoe", len(seen))
    checker.set_state(checker.state_from_observation(seen))
    assert not checker.is_over().any()


def test_an_illegal_interior_move_loses_and_a_terminal_parent_absorbs():
    """Expanding (root, occupied square) ends the game with the mover's loss and keeps the root's
    position; expanding below that node, or below a won game, repeats it with reward 0 and
    continuation 0."""
    search = rules_search("tictactoe", 0)
    greedy(search, "tictactoe", TICTACTOE_WIN, 8)  # sizes the node buffers for one root
    root = search.node_states[0, 0].copy()
    out = search._expand(np.array([0]), np.array([1]), 1)  # square 1 holds o's stone
    assert (out.reward[0], out.continuation[0], out.value[0]) == (ILLEGAL_REWARD, 0.0, 0.0)
    assert np.array_equal(search.node_states[0, 1], root) and search.node_terminal[0, 1]
    out = search._expand(np.array([0]), np.array([6]), 2)  # x wins
    assert (out.reward[0], out.continuation[0], out.value[0]) == (1.0, 0.0, 0.0)
    won = search.node_states[0, 2].copy()
    for parent, node, state in ((1, 3, root), (2, 4, won)):
        out = search._expand(np.array([parent]), np.array([2]), node)
        assert (out.reward[0], out.continuation[0], out.value[0]) == (0.0, 0.0, 0.0)
        assert np.array_equal(search.node_states[0, node], state) and search.node_terminal[0, node]
    # A live child gets f's prior with the occupied squares at (almost) zero.
    out = search._expand(np.array([0]), np.array([2]), 5)
    assert out.continuation[0] == 1.0 and out.reward[0] == 0.0
    assert (out.prior_logits[0, [0, 1, 2, 3, 4]] < -1e8).all()
    assert (out.prior_logits[0, [5, 6, 7, 8]] > -1e8).all()


def test_batched_roots_search_independently():
    """A batch of the win and the block gives each root the answer it gets alone."""
    search = rules_search("tictactoe", 1)
    win, win_legal = position("tictactoe", TICTACTOE_WIN)
    block, block_legal = position("tictactoe", TICTACTOE_BLOCK)
    rng = np.random.default_rng(0)
    batch = search.run(
        np.concatenate([win, block]), np.concatenate([win_legal, block_legal]), rng,
        temperature=0.0, add_noise=False, num_simulations=128,
    )  # fmt: skip
    assert batch.action.tolist() == [6, 7]
    assert search.node_states.shape == (2, 129, 23)


def test_make_search_follows_the_config():
    learned = load_config(CONFIGS / "tictactoe.toml")
    network, _ = build_network(learned)
    assert type(make_search(learned, network)) is NetworkSearch
    rules = load_config(CONFIGS / "tictactoe_alphazero.toml")
    assert type(make_search(rules, network)) is RulesSearch


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (
            ["game.name=CartPole-v1"],
            r"'search.model' = \"rules\" plays a game's own rules, and 'CartPole-v1' has no rules "
            r"model \(the games with one: tictactoe, connect_four\)",
        ),
        (["game.name=go"], "'go' has no rules model"),
        (["training.num_unroll_steps=3"], "set 'training.num_unroll_steps' = 0"),
        (["replay.reanalyse_fraction=0.5"], "'replay.reanalyse_fraction' > 0 reanalyses"),
        (["game.stack_frames=2"], "set 'game.stack_frames' = 1"),
    ],
)
def test_rules_config_errors_name_the_key(sets, message):
    with pytest.raises(ConfigError, match=message) as error:
        load_config(CONFIGS / "tictactoe_alphazero.toml", sets)
    assert "\n" not in str(error.value)
