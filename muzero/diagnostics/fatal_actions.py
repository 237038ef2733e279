"""Does the model know which actions end a MinAtar episode? The one-step Q of fatal and safe moves.

The agent plays episodes of its game (greedy on f's policy by default; or on the one-step Q, or
with its search). At every state each action is played once in a copy of the game
(`GymnasiumGame.action_outcomes`) to find the actions that end the episode at once ("fatal"; in
Freeway, a car's hit). Where a state has both fatal and safe actions (a choice point), the
model's one-step Q of every fatal action is compared with every safe one's. Reported:

- `q_auc`: the fraction of (fatal, safe) pairs at the choice points where the fatal action's Q
  is lower, ties half (0.5: the model cannot tell them apart; 1: it always can);
- `fatal_choices`: how often the acting policy took a fatal action where a safe one existed;
- `fatal_rate_by_action` and `q_mean_by_action` [A]: over the choice points, how often each
  action is fatal and its mean Q (an action seldom fatal yet with the lowest Q is one the model
  has not learned, such as a move self-play has stopped playing);
- `prior_auc`: the `q_auc` of a state-blind scorer that knows only `fatal_rate_by_action` (each
  action ranked by minus its fatal rate, ties half). The actions are not equally dangerous, so
  this, not 0.5, is what a Q that has learned anything about the states must beat;
- `q_auc_by_action` [A]: for each action, how often its Q where it is fatal is below its Q where
  it is safe, over the choice points (ties half; None without both): whether the model tells a
  deadly state from a safe one for the same move;
- `q_mean_by_outcome`: over every state played, each action's mean Q where it is fatal, where it
  earns a reward at once, and where it does neither ([A] each, None where an outcome never
  happened): a model that learned rewards but not deaths puts "fatal" near "neither".

"Fatal" is exact for the state the agent was in, including hazards it could not see (a car or
an enemy whose move timer is hidden), so even a perfect model stays below 1.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from muzero.diagnostics.one_step import one_step_q
from muzero.environment import make_game

if TYPE_CHECKING:
    from muzero.evaluation.agent import Agent

ACTING = ("raw", "q", "search")


def rank_auc(low: np.ndarray, high: np.ndarray) -> float:
    """P(x < y) for x from `low` [N] and y from `high` [M], ties counting half."""
    less = (low[:, None] < high[None, :]).mean()
    ties = (low[:, None] == high[None, :]).mean()
    return float(less + 0.5 * ties)


def pair_scores(scores: np.ndarray, fatal: np.ndarray) -> list[float]:
    """For every (fatal, safe) pair of scores [A] with the mask `fatal` [A]: 1 where the fatal
    action scores lower, 0.5 for a tie, else 0."""
    low, high = scores[fatal][:, None], scores[~fatal][None, :]
    return list(((low < high) + 0.5 * (low == high)).ravel().astype(float))


def prior_auc(fatal: list[np.ndarray]) -> float | None:
    """The fatal-vs-safe pair score of a state-blind scorer: each action scored by minus its
    fatal rate over the choice points' masks `fatal` (a list of [A] bool), ties counting half;
    None without choice points."""
    if not fatal:
        return None
    score = -np.mean(fatal, axis=0)
    wins = [rank_auc(score[f], score[~f]) * f.sum() * (~f).sum() for f in fatal]
    return float(sum(wins) / sum(f.sum() * (~f).sum() for f in fatal))


def auc_by_action(fatal: list[np.ndarray], q: list[np.ndarray]) -> list[float | None] | None:
    """[A]: for each action, how often its Q at the choice points where it is fatal is below its
    Q where it is safe (ties half; None without both), from the masks and Q (lists of [A]),
    rounded; None without choice points."""
    if not fatal:
        return None
    fatal_m, q_m = np.array(fatal, bool), np.array(q, np.float64)
    out: list[float | None] = []
    for a in range(fatal_m.shape[1]):
        low, high = q_m[fatal_m[:, a], a], q_m[~fatal_m[:, a], a]
        out.append(round(rank_auc(low, high), 4) if low.size and high.size else None)
    return out


def by_action(fatal: list[np.ndarray], q: list[np.ndarray]) -> dict[str, list[float] | None]:
    """Each action's fatal rate and mean Q [A] over the choice points' fatal masks and Q
    (lists of [A]); None for both without choice points."""
    if not fatal:
        return {"fatal_rate_by_action": None, "q_mean_by_action": None}
    return {
        "fatal_rate_by_action": [round(float(x), 4) for x in np.mean(fatal, axis=0)],
        "q_mean_by_action": [round(float(x), 4) for x in np.mean(q, axis=0)],
    }


def by_outcome(
    fatal: list[np.ndarray], reward: list[np.ndarray], q: list[np.ndarray]
) -> dict[str, list[float | None] | None]:
    """Each action's mean Q [A] where it is fatal, where it earns a reward and is not fatal,
    and where it does neither, over all states' masks, rewards and Q (lists of [A]); None for
    each without states."""
    if not q:
        return {"fatal": None, "reward": None, "neither": None}
    fatal_m, q_m = np.array(fatal, bool), np.array(q, np.float64)
    paid = (np.array(reward) > 0) & ~fatal_m
    out: dict[str, list[float | None] | None] = {}
    for name, mask in (("fatal", fatal_m), ("reward", paid), ("neither", ~fatal_m & ~paid)):
        out[name] = [
            round(float(q_m[mask[:, a], a].mean()), 4) if mask[:, a].any() else None
            for a in range(q_m.shape[1])
        ]
    return out


def can_step_copies(game_name: str) -> bool:
    """Whether the report can play `game_name`: a MinAtar game, whose copies can be stepped."""
    return game_name.startswith("MinAtar/")


def fatal_actions(agent: Agent, episodes: int, act: str = "raw", seed: int = 0) -> dict:
    """Play `episodes` episodes with `agent`, acting by `act` ("raw": argmax of f's policy,
    "q": of the one-step Q, "search": the search's move), and score its one-step Q on the
    fatal and safe actions of every state (see the module doc)."""
    if act not in ACTING:
        raise ValueError(f"act must be one of {', '.join(ACTING)}, got {act!r}")
    if not can_step_copies(agent.game):
        raise ValueError(f"{agent.game}: only MinAtar games can be stepped in copies")
    discount = agent.config.game.discount
    game = make_game(agent.config, 1, seed=seed, evaluation=True)
    q_pairs: list[float] = []
    point_fatal: list[np.ndarray] = []  # [A] per choice point
    point_q: list[np.ndarray] = []
    all_fatal: list[np.ndarray] = []  # [A] per state played
    all_reward: list[np.ndarray] = []
    all_q: list[np.ndarray] = []
    returns, steps, fatal_choices = [], 0, 0
    for episode in range(episodes):
        game.reset(seed=seed + episode)
        while not game.is_over()[0]:
            reward_now, fatal = game.action_outcomes(0)
            observation = game.observation()  # [1, *input]: the frame stack where there is one
            logits, q = one_step_q(agent.network, observation, discount)
            logits, q = logits[0], q[0].astype(np.float64)
            all_fatal.append(fatal)
            all_reward.append(reward_now)
            all_q.append(q)
            if act == "search":
                action = agent.analyse_batch(observation, game.legal_mask())[0].action
            else:
                action = int(np.argmax(logits if act == "raw" else q))
            if fatal.any() and not fatal.all():
                fatal_choices += int(fatal[action])
                q_pairs += pair_scores(q, fatal)
                point_fatal.append(fatal)
                point_q.append(q)
            game.step(np.array([action]))
            steps += 1
        returns.append(float(game.episode_return()[0]))
    return {
        "act": act,
        "episodes": episodes,
        "mean_return": float(np.mean(returns)) if returns else None,
        "steps": steps,
        "choice_points": len(point_fatal),
        "fatal_choices": fatal_choices,
        "pairs": len(q_pairs),
        "q_auc": float(np.mean(q_pairs)) if q_pairs else None,
        "prior_auc": prior_auc(point_fatal),
        **by_action(point_fatal, point_q),
        "q_auc_by_action": auc_by_action(point_fatal, point_q),
        "q_mean_by_outcome": by_outcome(all_fatal, all_reward, all_q),
    }


def format_fatal_actions(stats: dict) -> list[str]:
    """The report's lines of text."""

    def show(x: float | None) -> str:
        return "-" if x is None else f"{x:.3f}"

    lines = [
        f"fatal actions, acting by {stats['act']}: episodes {stats['episodes']}, mean return "
        f"{show(stats['mean_return'])}, steps {stats['steps']}, choice points "
        f"{stats['choice_points']}",
        f"  fatal moves taken {stats['fatal_choices']}; q_auc {show(stats['q_auc'])} over "
        f"{stats['pairs']} (fatal, safe) pairs, state-blind prior_auc {show(stats['prior_auc'])}",
    ]
    if stats["fatal_rate_by_action"] is not None:
        for a, (rate, q, auc) in enumerate(
            zip(
                stats["fatal_rate_by_action"],
                stats["q_mean_by_action"],
                stats["q_auc_by_action"],
                strict=True,
            )
        ):
            lines.append(
                f"  action {a}: fatal at {rate:.2f} of the choice points, mean Q {q:.3f}, "
                f"q_auc {show(auc)}"
            )
    return lines
