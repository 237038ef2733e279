"""One frame of a game: returns from the mover's side, golden frames, a model's numbers."""

from __future__ import annotations

import numpy as np
import pytest

from muzero.replay.logs.frames import GameView, ModelNumbers, realised_returns, render_step
from tests.replay.fixtures import X_WINS, tictactoe_game


def test_returns_are_from_the_mover_and_discounted() -> None:
    record = tictactoe_game(X_WINS, "g")  # x (player 0) wins with the 5th move
    np.testing.assert_allclose(realised_returns(record), [1, -1, 1, -1, 1])
    np.testing.assert_allclose(realised_returns(record, 0.5), [0.0625, -0.125, 0.25, -0.5, 1])
    single = tictactoe_game(X_WINS, "s")
    single.game = "cartpole"
    single.to_play[:] = 0
    single.rewards[:] = [1, 0, 2, 0, 0]
    np.testing.assert_allclose(realised_returns(single, 0.9), [2.62, 1.8, 2, 0, 0], rtol=1e-6)
    # n-step: z_0 = u_1 + 0.9 nu_1, nu_1 = -0.25.
    assert realised_returns(single, 0.9, td_steps=1)[0] == pytest.approx(1 - 0.9 * 0.25)


def test_render_step_golden() -> None:
    view = GameView.build(tictactoe_game(X_WINS, "a0-0", checkpoint_step=100))
    assert view.frame(1) == "\n".join(
        [
            "game a0-0 (tictactoe)   step 1/5   o to move   ckpt 100",
            "x . .",
            ". . .",
            ". . .",
            "o to play",
            "action 3",
            "value   search -0.250   return -1.000",
            "reward  real   +0.000",
            "visits  over 8 legal actions (entropy 1.67 nats)",
            *(f"  {a} ##                       0.071" for a in (1, 2)),
            "  3 ############             0.500 <",
            *(f"  {a} ##                       0.071" for a in (4, 5, 6, 7, 8)),
        ]
    ).replace("#", "\u2588")
    assert view.frame(5).splitlines() == [
        "game a0-0 (tictactoe)   end (5 steps)   ckpt 100",
        "x o .",
        "x o .",
        "x . .",
        "x won",
        "result: x won",
    ]


def test_render_step_with_model_top_actions_and_plain_observations() -> None:
    record = tictactoe_game(X_WINS, "g")
    model = ModelNumbers(value=np.full(5, 0.125), reward=np.full(5, -0.5))
    frame = render_step(record, 4, model=model, top=2, ascii_only=True)
    assert "value   search -0.500   return +1.000   model +0.125" in frame
    record.network_values = np.full(5, 0.75, np.float32)  # f's values, as the actor records them
    frame = render_step(record, 4, model=model, top=2, ascii_only=True)
    assert "value   search -0.500   network +0.750   return +1.000   model +0.125" in frame
    assert "reward  real   +1.000   model -0.500" in frame
    # 5 legal actions: the two likeliest (the chosen 2 first), then ties by action number.
    assert frame.splitlines()[-3:] == [
        "visits  over 5 legal actions (entropy 1.39 nats), top 2",
        "  2 ############             0.500 <",
        "  5 ###                      0.125",
    ]
    assert frame.splitlines()[1:5] == ["x o .", "x o .", ". . .", "x to play"]
    # Without a board kernel (an unknown game) the observation planes are drawn as stored
    # (tic-tac-toe's first axis is the display column): the mover's stones are x.
    record.game = "other"
    lines = render_step(record, 2).splitlines()
    assert lines[1:4] == ["x . .", "o . .", ". . ."]
    with pytest.raises(IndexError):
        render_step(record, 6)
