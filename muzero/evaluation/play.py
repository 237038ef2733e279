"""`muzero play CHECKPOINT`: a person plays a board game against the agent in the terminal.

Each turn shows the board; on the person's turn the legal moves (for tic-tac-toe, the number of
each empty square drawn in place); on the agent's turn its move, its value estimate and its most
visited moves. Input that is not a legal move is asked again; end of input or `q` quits.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

import games
from games.registry import action_id_help
from muzero.evaluation.agent import Agent, Analysis


def move_help(game: str, legal: np.ndarray) -> str:
    """How to name each legal move [A] bool of `game`."""
    describe = games.spec(game).move_help or action_id_help
    return describe(legal)


def describe_analysis(analysis: Analysis, top: int = 3) -> str:
    """The agent's move, its value estimate for itself and its top moves by visit share."""
    tops = ", ".join(f"{a} ({p:.0%}, q {q:+.2f})" for a, p, q in analysis.top_moves(top))
    return (
        f"agent plays {analysis.action}; it values its position at {analysis.root_value:+.2f} "
        f"(-1 loss .. +1 win); top moves: {tops}"
    )


def ask_move(
    legal: np.ndarray, input_fn: Callable[[str], str], output: Callable[[str], None]
) -> int | None:
    """Read a legal move from the person; None when they quit (q or end of input)."""
    while True:
        try:
            text = input_fn("your move: ").strip()
        except EOFError:
            return None
        if text.lower() in ("q", "quit", "exit"):
            return None
        try:
            move = int(text)
        except ValueError:
            output(f"{text!r} is not a move number; type one of the legal moves, or q to quit")
            continue
        if not 0 <= move < len(legal) or not legal[move]:
            output(f"{move} is not a legal move here")
            continue
        return move


def play_game(
    agent: Agent,
    human_seat: int,
    input_fn: Callable[[str], str] = input,
    output: Callable[[str], None] = print,
    num_simulations: int | None = None,
) -> float | None:
    """Play one game; return the person's outcome (+1, 0, -1), or None if they quit."""
    game = games.make(agent.game, num_envs=1)
    if game.num_players != 2:
        raise ValueError(f"muzero play is for two-player board games; {agent.game} is not one")
    output(
        f"{agent.game}: you play {'first' if human_seat == 0 else 'second'} against {agent.name}"
    )
    while True:
        output("")
        output(game.render(0))
        to_play = int(game.to_play()[0])
        legal = game.legal_mask()[0]
        if to_play == human_seat:
            output(move_help(agent.game, legal))
            move = ask_move(legal, input_fn, output)
            if move is None:
                output("quit")
                return None
        else:
            analysis = agent.analyse_batch(game.observation(), legal[None], num_simulations)[0]
            output(describe_analysis(analysis))
            move = analysis.action
        reward, done = game.step(np.array([move]))
        if done[0]:
            output("")
            output(game.render(0))
            outcome = float(reward[0]) * (1 if to_play == human_seat else -1)
            output({1.0: "you win", 0.0: "draw", -1.0: "the agent wins"}[outcome])
            return outcome
