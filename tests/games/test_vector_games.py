"""Board-game adapters: the numpy kernels against pettingzoo, move for move, and the registry."""

from __future__ import annotations

import numpy as np
import pytest

import games
from games import connect_four, tictactoe
from games.base import BoardVectorGame, VectorGame
from games.pettingzoo_board import PettingZooBoardGame

BOARD_GAMES = ["tictactoe", "connect_four"]
ENCODERS = {
    "tictactoe": tictactoe.encode_observation,
    "connect_four": connect_four.encode_observation,
}
PZ_IDS = {"tictactoe": "classic/tictactoe-v3", "connect_four": "classic/connect_four-v3"}


def _random_actions(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return np.where(mask, rng.random(mask.shape), -1.0).argmax(1)


def _raw_env(name: str):
    import pettingzoo

    return pettingzoo.make("aec", PZ_IDS[name])


@pytest.mark.parametrize("name", BOARD_GAMES)
def test_fast_matches_raw_pettingzoo_move_for_move(name: str) -> None:
    """Observations, masks, to_play, rewards, done: fast kernel == raw pettingzoo AEC envs."""
    num_envs, target_games = 50, 300
    rng = np.random.default_rng(1)
    fast = games.make(name, num_envs, backend="fast")
    envs = [_raw_env(name) for _ in range(num_envs)]
    for env in envs:
        env.reset(seed=0)
    encode = ENCODERS[name]
    finished = 0
    seen_seats = set()
    while finished < target_games:
        obs, mask, to_play = fast.observation(), fast.legal_mask(), fast.to_play()
        for i, env in enumerate(envs):
            agent = env.agent_selection
            raw = env.observe(agent)
            assert np.array_equal(encode(raw["observation"]), obs[i])
            assert np.array_equal(raw["action_mask"].astype(bool), mask[i])
            assert env.possible_agents.index(agent) == to_play[i]
        actions = _random_actions(mask, rng)
        movers = [env.agent_selection for env in envs]
        reward, done = fast.step(actions)
        for i, env in enumerate(envs):
            env.step(int(actions[i]))
            assert env.rewards[movers[i]] == reward[i]
            assert all(env.terminations.values()) == done[i]
            if done[i]:
                seen_seats.add((movers[i], float(reward[i])))
                # The terminal observation passes to the next player, as in pettingzoo.
                nxt = env.observe(env.agent_selection)
                assert np.array_equal(encode(nxt["observation"]), fast.observation()[i])
                assert env.possible_agents.index(env.agent_selection) == fast.to_play()[i]
                # Pettingzoo leaves the terminal mask set; we clear it.
                assert not fast.legal_mask()[i].any()
                env.reset(seed=0)
        finished += int(done.sum())
        fast.reset(done)
    # Both seats won at least once.
    assert {(a, 1.0) for a in envs[0].possible_agents} <= seen_seats


@pytest.mark.parametrize("name", BOARD_GAMES)
def test_fast_matches_pettingzoo_backend(name: str) -> None:
    """Through the VectorGame interface the two backends agree on every array, every move."""
    num_envs, target_games = 64, 400
    rng = np.random.default_rng(2)
    fast = games.make(name, num_envs, backend="fast")
    slow = games.make(name, num_envs, backend="pettingzoo")
    assert isinstance(slow, PettingZooBoardGame)
    for attr in (
        "num_actions",
        "num_players",
        "observation_shape",
        "observation_dtype",
        "max_moves",
    ):
        assert getattr(fast, attr) == getattr(slow, attr), attr
    finished = 0
    while finished < target_games:
        for f, s in [
            (fast.observation(), slow.observation()),
            (fast.legal_mask(), slow.legal_mask()),
            (fast.to_play(), slow.to_play()),
            (fast.is_over(), slow.is_over()),
        ]:
            assert f.dtype == s.dtype and f.shape == s.shape
            assert np.array_equal(f, s)
        actions = _random_actions(fast.legal_mask(), rng)
        rf, df = fast.step(actions)
        rs, ds = slow.step(actions)
        assert rf.dtype == np.float32 and df.dtype == bool
        assert np.array_equal(rf, rs) and np.array_equal(df, ds)
        for i in np.flatnonzero(df)[:2]:
            assert fast.history(i) == slow.history(i)
            assert fast.render(i).splitlines()[:3] == slow.render(i).splitlines()[:3]
        finished += int(df.sum())
        # Leave some finished games waiting a move before their reset.
        reset = df & (rng.random(num_envs) < 0.7) | fast.is_over() & ~df
        fast.reset(reset)
        slow.reset(reset)


@pytest.mark.parametrize("backend", ["fast", "pettingzoo"])
@pytest.mark.parametrize(
    ("name", "moves", "winner"),
    [
        ("tictactoe", [0, 1, 3, 4, 6], 0),  # squares 0, 3, 6: a line
        ("tictactoe", [0, 1, 3, 4, 8, 7], 1),  # squares 1, 4, 7
        ("tictactoe", [0, 4, 8, 1, 7, 6, 2, 5, 3], -1),  # a full board, no line
        ("connect_four", [0, 1, 0, 1, 0, 1, 0], 0),  # vertical in column 0
        ("connect_four", [0, 1, 0, 1, 0, 1, 2, 1], 1),  # vertical in column 1
        ("connect_four", [0, 0, 1, 1, 2, 2, 3], 0),  # bottom row
        ("connect_four", [0, 1, 1, 2, 2, 3, 2, 3, 3, 6, 3], 0),  # rising diagonal
    ],
)
def test_mover_reward_and_done(name: str, backend: str, moves: list[int], winner: int) -> None:
    """The winning move gives +1 to its mover, nothing before; a full board is a 0 draw."""
    game = games.make(name, 2, backend=backend)
    for ply, a in enumerate(moves):
        mover = game.to_play()[0]
        assert mover == ply % 2
        reward, done = game.step(np.array([a, 0 if ply == 0 else game.legal_mask()[1].argmax()]))
        last = ply == len(moves) - 1
        assert bool(done[0]) == last
        assert reward[0] == (1.0 if last and winner >= 0 else 0.0)
    assert game.is_over()[0]
    assert not game.legal_mask()[0].any()
    assert game.history(0) == moves
    if backend == "fast":
        assert game.winner()[0] == winner
        assert game.render(0).splitlines()[-1] == ("draw" if winner < 0 else f"{'xo'[winner]} won")


@pytest.mark.parametrize("backend", ["fast", "pettingzoo"])
@pytest.mark.parametrize("name", BOARD_GAMES)
def test_illegal_actions_raise_and_change_nothing(name: str, backend: str) -> None:
    """Occupied cells, full columns and out-of-range actions raise before any game moves."""
    game = games.make(name, 3, backend=backend)
    # Game 0 fills column 0 (connect four) or square 4; games 1 and 2 keep action 1 legal.
    opening = (
        [[0, 4 + k % 2, 5 - k % 2] for k in range(6)] if name == "connect_four" else [[4, 0, 0]]
    )
    for actions in opening:
        game.step(np.array(actions))
    occupied = 0 if name == "connect_four" else 4

    def snapshot() -> list[np.ndarray]:
        history = [np.array(game.history(i)) for i in range(3)]
        return [game.observation(), game.legal_mask(), game.to_play(), *history]

    before = snapshot()
    for bad in (occupied, -1, game.num_actions):
        with pytest.raises(ValueError, match=f"illegal action in {name}: game 0: action {bad}$"):
            game.step(np.array([bad, 1, 1]))
        for x, y in zip(before, snapshot(), strict=True):
            assert np.array_equal(x, y)
    game.step(np.array([1, 1, 1]))  # still playable afterwards
    with pytest.raises(ValueError, match="shape"):
        game.step(np.array([1, 2]))
    with pytest.raises(ValueError, match="integers"):
        game.step(np.array([1.0, 2.0, 3.0]))


@pytest.mark.parametrize("backend", ["fast", "pettingzoo"])
def test_finished_games_wait_for_reset(backend: str) -> None:
    """A finished game ignores its action, reports no reward and no new done, until reset."""
    game = games.make("tictactoe", 2, backend=backend)
    for a, b in zip([0, 1, 3, 4, 6], [4, 0, 8, 2, 6], strict=True):
        reward, done = game.step(np.array([a, b]))
    assert done.tolist() == [True, False] and reward.tolist() == [1.0, 0.0]
    obs0 = game.observation()[0]
    reward, done = game.step(np.array([-5, 3]))  # game 0 is over: its action is not read
    assert reward[0] == 0 and not done[0]
    assert np.array_equal(game.observation()[0], obs0)
    assert game.is_over().tolist() == [True, False]
    game.reset(np.array([True, False]))
    assert game.history(0) == [] and game.history(1) == [4, 0, 8, 2, 6, 3]
    assert not game.is_over().any()
    assert game.legal_mask()[0].all() and game.to_play()[0] == 0


@pytest.mark.parametrize("name", BOARD_GAMES)
def test_encode_observation(name: str) -> None:
    """encode_observation maps pettingzoo's [H, W, 2] planes (single or batched) to ours."""
    env = _raw_env(name)
    env.reset(seed=0)
    game = games.make(name, 1)
    for a in [2, 4, 3]:
        env.step(a)
        game.step(np.array([a]))
    raw = env.observe(env.agent_selection)["observation"]
    enc = ENCODERS[name](raw)
    assert enc.dtype == game.observation_dtype and enc.shape == game.observation_shape
    assert np.array_equal(enc, game.observation()[0])
    assert np.array_equal(ENCODERS[name](raw[None].repeat(3, 0)), game.observation().repeat(3, 0))
    with pytest.raises(ValueError, match="shape"):
        ENCODERS[name](raw[..., :1])


def test_tictactoe_layout_facts() -> None:
    """Square a sits at display row a % 3, column a // 3; obs[:, i, j] is square 3i + j."""
    game = games.make("tictactoe", 1)
    game.step(np.array([1]))  # x on square 1: display row 1, column 0
    game.step(np.array([5]))  # o on square 5: display row 2, column 1
    assert game.render(0).splitlines()[:3] == [". . .", "x . .", ". o ."]
    obs = game.observation()[0]  # x to play: plane 0 is x
    assert obs[0, 0, 1] == 1 and obs[1, 1, 2] == 1 and obs.sum() == 2
    squares = tictactoe.board_from_history([1, 5])
    enc_obs, legal, to_play = tictactoe.encode_board(squares)
    assert np.array_equal(enc_obs, obs) and to_play == 0
    assert np.array_equal(legal, game.legal_mask()[0])


def test_connect_four_layout_facts() -> None:
    """Row 0 is the top; a stone lands on the lowest empty row of its column."""
    game = games.make("connect_four", 1)
    game.step(np.array([3]))
    game.step(np.array([3]))
    obs = game.observation()[0]  # x to play
    assert obs[0, 5, 3] == 1 and obs[1, 4, 3] == 1 and obs.sum() == 2
    board = connect_four.board_from_history([3, 3])
    assert board[5, 3] == 1 and board[4, 3] == 2


def test_make_registry() -> None:
    """`games.make` picks backends, builds the right types and names the known games on error."""
    ttt = games.make("tictactoe", 4)
    assert isinstance(ttt, tictactoe.TicTacToe)
    assert isinstance(ttt, VectorGame) and isinstance(ttt, BoardVectorGame)
    assert isinstance(games.make("connect_four", 2), connect_four.ConnectFour)
    assert isinstance(games.make("connect_four", 2, backend="pettingzoo"), BoardVectorGame)
    assert ttt.observation_shape == (2, 3, 3) and ttt.num_actions == 9 and ttt.max_moves == 9
    with pytest.raises(
        ValueError, match=r"known: .*chess, connect_four, go, tictactoe.*'connect_four'"
    ):
        games.make("connect4", 1)
    with pytest.raises(ValueError, match="did you mean 'tictactoe'"):
        games.make("tic_tac_toe", 1)
    with pytest.raises(ValueError, match="unknown backend"):
        games.make("tictactoe", 1, backend="gpu")
    with pytest.raises(ValueError, match="no 'fast' backend"):
        games.make("go", 1, backend="fast")


def test_pettingzoo_go_and_chess() -> None:
    """The generic adapter runs go and chess; go of two sizes in one process do not interfere."""
    rng = np.random.default_rng(0)
    go9 = games.make("go", 2)
    go5 = games.make("go", 2, board_size=5)
    alone = games.make("go", 1)
    assert go9.observation_shape == (17, 9, 9) and go9.num_actions == 82 and go9.max_moves == 162
    assert go5.observation_shape == (17, 5, 5) and go5.num_actions == 26
    for _ in range(6):
        a9 = _random_actions(go9.legal_mask(), rng)
        go5.step(_random_actions(go5.legal_mask(), rng))
        go9.step(a9)
        alone.step(a9[:1])
        assert np.array_equal(go9.observation()[:1], alone.observation())
        assert np.array_equal(go9.legal_mask()[:1], alone.legal_mask())
    capped = games.make("go", 1, board_size=5, max_moves=4)
    for ply in range(4):
        reward, done = capped.step(_random_actions(capped.legal_mask(), rng))
        assert bool(done[0]) == (ply == 3) and reward[0] == 0
    assert capped.is_over()[0] and not capped.legal_mask().any()
    chess = games.make("chess", 2)
    assert chess.observation_shape == (111, 8, 8) and chess.num_actions == 4672
    for _ in range(4):
        chess.step(_random_actions(chess.legal_mask(), rng))
    assert chess.history(0) and "K" in chess.render(0)


def test_pettingzoo_last_reward_fact() -> None:
    """Pettingzoo's last() shows the loser its -1 first, so reading it would sign rewards wrong."""
    env = _raw_env("tictactoe")
    env.reset(seed=0)
    for a in [0, 1, 3, 4, 6]:
        env.step(a)
    _, reward, terminated, _, _ = env.last()
    assert terminated and reward == -1 and env.rewards["player_1"] == 1


def test_action_planes_draw_where_each_action_plays() -> None:
    # Tic-tac-toe: the plane of action a is the stone it places (seen as the opponent's stone
    # once the turn has passed). Connect four: the whole column the stone drops into.
    ttt = games.make("tictactoe", num_envs=9)
    planes = ttt.action_planes()
    assert planes.shape == (9, 1, 3, 3) and planes.dtype == np.float32
    ttt.step(np.arange(9))
    assert np.array_equal(ttt.observation()[:, 1], planes[:, 0])
    c4 = games.make("connect_four", num_envs=1).action_planes()
    assert c4.shape == (7, 1, 6, 7)
    assert np.array_equal(c4[3, 0].sum(0), [0, 0, 0, 6, 0, 0, 0])
    assert c4.sum() == 42
