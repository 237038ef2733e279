"""`muzero play`: a person against the agent in the terminal."""

import numpy as np

from muzero import load_agent
from muzero.evaluation.play import move_help, play_game


def scripted(lines):
    it = iter(lines)

    def input_fn(prompt):
        try:
            return next(it)
        except StopIteration:
            raise EOFError from None

    return input_fn


def test_play_asks_again_on_bad_input_and_finishes_a_game(run_dir):
    agent = load_agent(run_dir / "checkpoints")
    out: list[str] = []
    # Garbage, an out-of-range move, then every square in turn: taken ones are refused.
    moves = ["hello", "42", *[str(a) for a in range(9)] * 2]
    outcome = play_game(agent, 0, scripted(moves), out.append)
    text = "\n".join(out)
    assert outcome in (1.0, 0.0, -1.0)
    assert "'hello' is not a move number" in text and "42 is not a legal move" in text
    assert "agent plays" in text and "top moves" in text
    assert any(s in text for s in ("you win", "draw", "the agent wins"))


def test_play_quits_on_end_of_input(run_dir):
    agent = load_agent(run_dir / "checkpoints")
    out: list[str] = []
    assert play_game(agent, 1, scripted([]), out.append) is None
    assert out[-1] == "quit"


def test_move_help_draws_tictactoe_squares_in_place():
    legal = np.ones(9, bool)
    legal[4] = False
    text = move_help("tictactoe", legal)
    # Action a is display row a % 3, column a // 3.
    assert text.splitlines()[1:] == ["0 3 6", "1 . 7", "2 5 8"]
    assert move_help("connect_four", np.ones(7, bool)).endswith("0 1 2 3 4 5 6")
