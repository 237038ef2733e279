"""One frame of a recorded game as text: the board or observation, the numbers, the visit bars.

Everything here is pure (records in, text out). Perspective of the numbers in a frame (every one
is from the side to move at step t):

- ``search``: the recorded root value nu_t of the search at step t;
- ``network``: f's value of the root before the search, where the record has it;
- ``return``: the return that actually followed, z_t = sum_i d^i u_{t+1+i} with the per-ply
  discount d = gamma (one player) or -gamma (two players, whose rewards alternate sides), from
  `targets.n_step_values` with ``td_steps`` (0: Monte Carlo to the end; a cut game bootstraps
  from its last root value, as in training);
- ``reward``: u_{t+1} = rewards[t], what the mover got right after action a_t;
- with a model (``--model``): its value v^0 = f(h(o_t)) and its reward r^1 = g(h(o_t), a_t).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import games
from muzero.replay.logs.catalog import Entry
from muzero.replay.logs.listing import is_two_player, outcome_text, player_marks, summary_row
from muzero.replay.records import GameRecord
from muzero.replay.store.foxglove import image_layout, observation_pixels, policy_entropy
from muzero.replay.targets import n_step_values, ply_discount

# Marks of the two planes (mover, other) of a two-plane board observation.
_MARKS = "xo"


@dataclass
class ModelNumbers:
    """What a model predicts along a recorded game, for the stepping view."""

    value: np.ndarray  # [T] v^0 = f(h(o_t)), from the side to move at t
    reward: np.ndarray  # [T] r^1 = reward of g(h(o_t), a_t): predicts rewards[t]
    label: str = "model"


def realised_returns(record: GameRecord, discount: float = 1.0, td_steps: int = 0) -> np.ndarray:
    """z_t [T], the return that followed each step, from the side to move (see module doc)."""
    d = ply_discount(discount, is_two_player(record))
    return n_step_values(
        record.rewards, record.root_values, td_steps, d, terminated=bool(record.terminated)
    )


def board_texts(record: GameRecord) -> list[str] | None:
    """The board before each step and after the last, [T + 1] strings, for board games.

    The board is rebuilt by playing the recorded actions in the game's own kernel; None when
    the game has no kernel here or the actions are not a legal game from the start.
    """
    spec = games.lookup(record.game)
    if spec is None or not spec.replays_moves:
        return None
    game = games.make(record.game, num_envs=1)
    texts = [game.render(0)]
    try:
        for action in record.actions.tolist():
            game.step(np.array([action]))
            texts.append(game.render(0))
    except ValueError:
        return None
    return texts


_SHADES = " .:-=+*#%@"


def observation_text(observation: np.ndarray, to_play: int = 0, max_width: int = 48) -> str:
    """A text drawing of one observation: shaded pixels, a grid of planes, or the numbers."""
    pixels = observation_pixels(observation)
    if pixels is not None:
        grey = pixels if pixels.ndim == 2 else pixels.astype(np.float32).mean(-1)
        step = max(1, math.ceil(grey.shape[1] / max_width))
        # Terminal cells are about twice as tall as wide: take every other row of a column step.
        small = grey[:: 2 * step, ::step]
        index = (small.astype(np.float32) / 256 * len(_SHADES)).astype(int)
        return "\n".join("".join(_SHADES[i] for i in row) for row in index)
    if observation.ndim == 3 and observation.shape[0] <= 8:
        # Planes of a board: the mark of the first plane that is set; 2 planes are (mover, other).
        marks = (
            (_MARKS[to_play % 2], _MARKS[1 - to_play % 2])
            if observation.shape[0] == 2
            else "abcdefgh"
        )
        rows = []
        for i in range(observation.shape[1]):
            cells = []
            for j in range(observation.shape[2]):
                set_planes = np.flatnonzero(observation[:, i, j])
                cells.append(marks[set_planes[0]] if set_planes.size else ".")
            rows.append(" ".join(cells))
        return "\n".join(rows)
    flat = np.asarray(observation).ravel()
    shown = " ".join(f"{x:.3g}" for x in flat[:16].tolist())
    return f"observation [{' x '.join(map(str, observation.shape))}]: {shown}" + (
        " ..." if flat.size > 16 else ""
    )


def _player(record: GameRecord, t: int) -> str:
    if not is_two_player(record) or t >= record.length:
        return ""
    p = int(record.to_play[t])
    marks = player_marks(record)
    return f"{marks[p]} to move" if marks else f"player {p} to move"


def _num(x: float) -> str:
    return f"{x:+.3f}" if math.isfinite(x) else "  n/a"


def render_step(
    record: GameRecord,
    t: int,
    *,
    returns: np.ndarray | None = None,
    board: Sequence[str] | None = None,
    model: ModelNumbers | None = None,
    show_board: bool = True,
    ascii_only: bool = False,
    top: int = 10,
    bar_width: int = 24,
) -> str:
    """The text frame of step t (0 <= t <= T; t = T is the final position).

    ``returns`` [T] from `realised_returns` (default: Monte Carlo, undiscounted); ``board``
    [T + 1] from `board_texts` (default: those, or else a drawing of the observation array, in
    the array's own layout); ``model`` adds the
    model's value and reward. The visit distribution is the search policy target over the legal
    actions, as bars; with more than ``top`` legal actions only the ``top`` likeliest (and the
    chosen one) are shown.
    """
    length = record.length
    if not 0 <= t <= length:
        raise IndexError(f"step {t} outside 0..{length} of game {record.game_id!r}")
    if returns is None:
        returns = realised_returns(record)
    if board is None and show_board:
        board = board_texts(record)
    lines = []
    who = _player(record, t)
    head = f"game {record.game_id}" + (f" ({record.game})" if record.game else "")
    where = f"step {t}/{length}" if t < length else f"end ({length} steps)"
    lines.append("   ".join(x for x in (head, where, who, f"ckpt {record.checkpoint_step}") if x))
    if show_board:
        if board is not None:
            lines.extend(board[t].splitlines())
        elif t < length:
            to_play = int(record.to_play[t])
            lines.extend(observation_text(record.observations[t], to_play).splitlines())
    if t == length:
        lines.append(f"result: {outcome_text(record)}")
        return "\n".join(lines)
    action = int(record.actions[t])
    value, ret, reward = float(record.root_values[t]), float(returns[t]), float(record.rewards[t])
    model_value = model_reward = ""
    if model is not None:
        model_value = f"   {model.label} {_num(float(model.value[t]))}"
        model_reward = f"   {model.label} {_num(float(model.reward[t]))}"
    lines.append(f"action {action}")
    # f's value when the actor played the move (where recorded), beside the search's mean.
    played = record.network_values
    network = f"   network {_num(float(played[t]))}" if played is not None else ""
    lines.append(f"value   search {_num(value)}{network}   return {_num(ret)}{model_value}")
    lines.append(f"reward  real   {_num(reward)}{model_reward}")
    legal = np.flatnonzero(record.legal_masks[t])
    policy = record.policy_targets[t]
    entropy = float(policy_entropy(policy[None])[0])
    shown = legal
    if len(legal) > top:
        order = legal[np.argsort(-policy[legal], kind="stable")][:top]
        shown = np.sort(np.union1d(order, [action]))
    lines.append(
        f"visits  over {len(legal)} legal actions (entropy {entropy:.2f} nats)"
        + (f", top {top}" if len(legal) > top else "")
    )
    block = "#" if ascii_only else "\u2588"
    width = len(str(record.num_actions - 1))
    for a in shown.tolist():
        p = float(policy[a])
        bar = block * int(round(p * bar_width)) if math.isfinite(p) else "?"
        mark = " <" if a == action else ""
        lines.append(f"  {a:>{width}} {bar:<{bar_width}} {p:5.3f}{mark}")
    if action not in legal:
        lines.append(f"  (action {action} was not marked legal)")
    return "\n".join(lines)


@dataclass
class GameView:
    """Everything the frames of one game need, computed once."""

    record: GameRecord
    returns: np.ndarray  # [T]
    board: list[str] | None  # [T + 1]
    model: ModelNumbers | None = None

    @classmethod
    def build(
        cls,
        record: GameRecord,
        discount: float = 1.0,
        td_steps: int = 0,
        model: ModelNumbers | None = None,
    ) -> GameView:
        """Returns with the log's discount, the boards of a board game, the model's numbers."""
        return cls(record, realised_returns(record, discount, td_steps), board_texts(record), model)

    @property
    def num_frames(self) -> int:
        """T + 1: one frame per step and the final position."""
        return self.record.length + 1

    def frame(self, t: int, **kwargs: Any) -> str:
        """`render_step` of step t with this view's numbers."""
        return render_step(
            self.record, t, returns=self.returns, board=self.board, model=self.model, **kwargs
        )


def _floats(a: np.ndarray) -> list[float | None]:
    return [float(x) if math.isfinite(x) else None for x in np.asarray(a, np.float64).tolist()]


def game_json(view: GameView, path: str) -> dict[str, Any]:
    """One game as plain JSON values: its summary, then every step with the viewer's numbers."""
    r = view.record
    entropy = policy_entropy(r.policy_targets)
    steps = []
    for t in range(r.length):
        legal = np.flatnonzero(r.legal_masks[t]).tolist()
        step = {
            "index": t,
            "to_play": int(r.to_play[t]),
            "action": int(r.actions[t]),
            "reward": _floats(r.rewards[t : t + 1])[0],
            "root_value": _floats(r.root_values[t : t + 1])[0],
            "return": _floats(view.returns[t : t + 1])[0],
            "legal_actions": legal,
            "policy_target": _floats(r.policy_targets[t]),
            "policy_entropy": float(entropy[t]),
            "observation": r.observations[t].tolist(),
        }
        if r.network_values is not None:
            step["network_value"] = _floats(r.network_values[t : t + 1])[0]
        if view.model is not None:
            step["model_value"] = _floats(view.model.value[t : t + 1])[0]
            step["model_reward"] = _floats(view.model.reward[t : t + 1])[0]
        if view.board is not None:
            step["board"] = view.board[t]
        steps.append(step)
    out = summary_row(Entry(r, path))
    out["steps"] = steps
    if view.board is not None:
        out["final_board"] = view.board[-1]
    return out


def image_frames(record: GameRecord) -> list[np.ndarray] | None:
    """Pixels of each step's observation [T] for image-like games, else None."""
    if image_layout(record.observations.shape[1:]) is None:
        return None
    return [observation_pixels(o) for o in record.observations]  # type: ignore[misc]
