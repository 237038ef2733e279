"""Does the model know which actions end a MinAtar episode? A probe of a checkpoint's one-step Q.

Plays `--episodes` episodes with the checkpoint (greedy on f's policy by default, `--act search`
for its search, `--act q` for the model's one-step Q). At every state it steps a copy of the game
(without sticky actions) once per action to find the actions that end the episode at once
("fatal"). Freeway's episodes end only at its time limit, so there a move is fatal when a car hits
the chicken in that frame and sends it back to the bottom. Where a state has both fatal and safe
actions, it compares the model's one-step Q(s, a) = r + discount * v(g(s, a)) of every fatal
action with every safe one. Reported:

- `q_auc`: the fraction of (fatal, safe) pairs where the fatal action's Q is lower (0.5 = the
  model cannot tell them apart; 1 = it always can);
- `fatal_choices`: how often the acting policy took a fatal action where a safe one existed;
- `fatal_rate_by_action` and `q_mean_by_action` [A]: over those choice points, how often each
  action is fatal and its mean Q (an action that is seldom fatal yet has the lowest Q is one the
  model has not learned, such as a move self-play has stopped playing);
- `prior_auc`: the `q_auc` of a state-blind scorer that knows only `fatal_rate_by_action` (it
  ranks each action by minus its fatal rate at these same choice points, ties counting half).
  The actions are not equally dangerous (in Asterix 'down' is fatal far more often than
  waiting), so this, not 0.5, is what a Q that has learned anything about the states must beat;
- `q_auc_by_action` [A]: for each action, how often its Q is lower at the choice points where it
  is fatal than at those where it is safe (ties half; None without both): whether the model
  tells a deadly state from a safe one for the same move;
- `q_mean_by_outcome`: over every state played, each action's mean Q where it is fatal, where it
  earns a reward at once, and where it does neither ([A] each, None where an outcome never
  happened): a model that learned rewards but not deaths puts "fatal" near "neither".

MinAtar's spawns happen inside a step, so a copy of the game with its random state replays the
same spawn: "fatal" is exact for the state the agent was in, including hazards it could not see
(a car or enemy whose move timer is hidden), so even a perfect model stays below 1.

`--dqn` scores a Q-network saved by `bench_dqn_minatar.py --save` the same way (its Q is both
the policy and the one-step Q), so the yardstick's Q can be compared with the model's.

Usage: python scripts/probe_fatal_actions.py CHECKPOINT [--episodes 10] [--act raw|q|search]
       python scripts/probe_fatal_actions.py DQN_FILE --dqn [--episodes 10]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import copy

import numpy as np
import torch
from benchlib import print_result
from q_spread import one_step_q

import muzero
from muzero.runtime import configure_torch


def freeway_hit(before, after, game_action: int, reward: float) -> bool:
    """Whether one step of a MinAtar Freeway game from `before` to `after` (its Env objects) with
    `game_action` ended in a car sending the chicken back to the bottom (row 9)."""
    # Where the move alone puts the chicken: a hit is a return to row 9 from anywhere else.
    moved = before.pos
    if before.move_timer == 0:
        move = before.action_map[game_action]
        moved = max(0, moved - 1) if move == "u" else min(9, moved + 1) if move == "d" else moved
    return reward == 0 and moved != 9 and after.pos == 9


def step_outcomes(env) -> tuple[np.ndarray, np.ndarray]:
    """(reward [A], fatal [A] bool) of each action, by stepping copies of the MinAtar game once;
    in Freeway a car's hit counts as fatal."""
    base = env.unwrapped
    freeway = base.game.env_name == "freeway"
    reward = np.zeros(len(base.action_set), np.float64)
    fatal = np.zeros(len(base.action_set), bool)
    for a, game_action in enumerate(base.action_set):
        game = copy.deepcopy(base.game.env)
        reward[a], fatal[a] = game.act(game_action)
        if freeway:
            fatal[a] |= freeway_hit(base.game.env, game, game_action, reward[a])
    return reward, fatal


def rank_auc(low: np.ndarray, high: np.ndarray) -> float:
    """P(x < y) for x from `low` [N] and y from `high` [M], ties counting half."""
    less = (low[:, None] < high[None, :]).mean()
    ties = (low[:, None] == high[None, :]).mean()
    return float(less + 0.5 * ties)


def prior_auc(fatal: list[np.ndarray]) -> float | None:
    """The fatal-vs-safe pair score of a state-blind scorer: each action scored by minus its
    fatal rate over the choice points' masks `fatal` (a list of [A] bool), ties counting half;
    None without choice points."""
    if not fatal:
        return None
    score = -np.mean(fatal, axis=0)
    wins = [rank_auc(score[f], score[~f]) * f.sum() * (~f).sum() for f in fatal]
    return float(sum(wins) / sum(f.sum() * (~f).sum() for f in fatal))


def action_aucs(fatal: np.ndarray, q: np.ndarray) -> tuple[list[float | None], float | None]:
    """Per action [A], how often its Q in the states [N] where it is fatal is below its Q in
    those where it is safe (ties half; None without both), and the same pooled over the actions
    weighted by their pairs (None without any), from fatal [N, A] bool and Q [N, A]."""
    per_action: list[float | None] = []
    wins = pairs = 0.0
    for a in range(fatal.shape[1]):
        low, high = q[fatal[:, a], a], q[~fatal[:, a], a]
        if not (low.size and high.size):
            per_action.append(None)
            continue
        auc = rank_auc(low, high)
        per_action.append(auc)
        wins += auc * low.size * high.size
        pairs += low.size * high.size
    return per_action, (wins / pairs if pairs else None)


def auc_by_action(fatal: list[np.ndarray], q: list[np.ndarray]) -> list[float | None] | None:
    """[A]: `action_aucs` per action over the choice points' masks and Q (lists of [A]),
    rounded; None without choice points."""
    if not fatal:
        return None
    per_action, _ = action_aucs(np.array(fatal, bool), np.array(q, np.float64))
    return [None if auc is None else round(auc, 4) for auc in per_action]


def by_outcome(
    fatal: list[np.ndarray], reward: list[np.ndarray], q: list[np.ndarray]
) -> dict[str, list[float | None]]:
    """Each action's mean Q [A] where it is fatal, where it earns a reward and is not fatal,
    and where it does neither, over all states' masks and Q (lists of [A])."""
    fatal_m, q_m = np.array(fatal, bool), np.array(q, np.float64)
    paid = (np.array(reward) > 0) & ~fatal_m
    out: dict[str, list[float | None]] = {}
    for name, mask in (("fatal", fatal_m), ("reward", paid), ("neither", ~fatal_m & ~paid)):
        out[name] = [
            round(float(q_m[mask[:, a], a].mean()), 4) if mask[:, a].any() else None
            for a in range(q_m.shape[1])
        ]
    return out


def pair_wins(scores: np.ndarray, fatal: np.ndarray) -> list[bool]:
    """For every (fatal, safe) pair: whether the fatal action scores lower."""
    return list((scores[fatal][:, None] < scores[~fatal][None, :]).ravel())


class ModelScorer:
    """A MuZero checkpoint: f's policy logits [A] and the one-step Q [A] of g and f at each frame,
    which it encodes once (with the frame history the agent keeps)."""

    def __init__(self, path: str):
        self.agent = muzero.load_agent(path)
        self.game, self.step = self.agent.config.game, self.agent.step
        self._encoded: np.ndarray | None = None

    def reset(self) -> None:
        self.agent.reset()

    def scores(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._encoded = self.agent.encoder.encode(observation)
        logits, q = one_step_q(self.agent.network, self._encoded[None], self.game.discount)
        return logits[0], q[0]

    def search_action(self) -> int:
        """The search's move at the frame last scored."""
        # From the encoded frame: agent.analyse would encode (push) the frame again.
        legal = np.ones((1, self.agent.num_actions), bool)
        return self.agent.analyse_batch(self._encoded[None], legal)[0].action

    def record_action(self, action: int) -> None:
        self.agent.encoder.record_action(action)


class DQNScorer:
    """A Q-network saved by `bench_dqn_minatar.py --save`, scored like the model: its Q [A]
    stands for both the policy logits and the one-step Q. It keeps no history and has no search."""

    def __init__(self, path: str):
        from bench_dqn_minatar import QNetwork, game_config, to_planes

        saved = torch.load(path, map_location="cpu", weights_only=True)
        self.game = game_config(saved["game"])
        weights = saved["state_dict"]
        self.net = QNetwork(weights["conv.weight"].shape[1], weights["q.weight"].shape[0])
        self.net.load_state_dict(weights)
        self.to_planes = to_planes
        self.step = None

    def reset(self) -> None:
        pass

    def scores(self, observation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with torch.inference_mode():
            q = self.net(torch.from_numpy(self.to_planes(observation)).float()[None])[0].numpy()
        return q, q

    def record_action(self, action: int) -> None:
        pass


def by_action(fatal: list[np.ndarray], q: list[np.ndarray]) -> dict[str, list[float] | None]:
    """Each action's fatal rate and mean Q [A] over the choice points' fatal masks and Q
    (lists of [A]); None for both without choice points."""
    if not fatal:
        return {"fatal_rate_by_action": None, "q_mean_by_action": None}
    return {
        "fatal_rate_by_action": [round(float(x), 4) for x in np.mean(fatal, axis=0)],
        "q_mean_by_action": [round(float(x), 4) for x in np.mean(q, axis=0)],
    }


def choose_action(
    scorer: ModelScorer | DQNScorer, act: str, logits: np.ndarray, q: np.ndarray
) -> int:
    """The acting policy's move at the frame last scored: the search's (`act` "search"), or the
    argmax of f's policy logits [A] ("raw") or of the one-step Q [A] ("q")."""
    if act == "search":
        return scorer.search_action()
    return int(np.argmax(logits if act == "raw" else q))


def result_header(checkpoint: str, step: int | None, act: str, returns: list[float]) -> dict:
    """The first keys of a probe's JSON result: what was played and its mean return."""
    return {
        "checkpoint": checkpoint,
        "step": step,
        "act": act,
        "episodes": len(returns),
        "mean_return": float(np.mean(returns)),
    }


def main() -> None:
    """Parse arguments, play the episodes and print the probe's figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--act", choices=("raw", "q", "search"), default="raw")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--dqn",
        action="store_true",
        help="CHECKPOINT is a Q-network saved by bench_dqn_minatar.py --save (acts argmax Q)",
    )
    args = parser.parse_args()
    configure_torch()
    if args.dqn and args.act == "search":
        raise SystemExit("--dqn has no search: use --act raw or q (both act argmax Q)")
    scorer = DQNScorer(args.checkpoint) if args.dqn else ModelScorer(args.checkpoint)
    name = scorer.game.name
    if not name.startswith("MinAtar/"):
        raise SystemExit(f"{args.checkpoint}: a {name} checkpoint; this probe needs MinAtar")
    import gymnasium
    import minatar.gym

    minatar.gym.register_envs()
    env = gymnasium.make(name, sticky_action_prob=scorer.game.sticky_action_prob)
    q_pairs: list[bool] = []
    point_fatal: list[np.ndarray] = []  # [A] per choice point
    point_q: list[np.ndarray] = []
    all_fatal: list[np.ndarray] = []  # [A] per state played
    all_reward: list[np.ndarray] = []
    all_q: list[np.ndarray] = []
    returns, steps, fatal_choices = [], 0, 0
    for episode in range(args.episodes):
        observation, _ = env.reset(seed=args.seed + episode)
        scorer.reset()
        done, episode_return = False, 0.0
        while not done:
            reward_now, fatal = step_outcomes(env)
            logits, q = scorer.scores(np.asarray(observation))
            all_fatal.append(fatal)
            all_reward.append(reward_now)
            all_q.append(np.asarray(q, np.float64))
            action = choose_action(scorer, args.act, logits, q)
            scorer.record_action(action)
            if fatal.any() and not fatal.all():
                fatal_choices += int(fatal[action])
                q_pairs += pair_wins(q, fatal)
                point_fatal.append(fatal)
                point_q.append(np.asarray(q, np.float64))
            observation, reward, terminated, truncated, _ = env.step(action)
            episode_return += float(reward)
            steps += 1
            done = terminated or truncated
        returns.append(episode_return)
        print(f"episode {episode}: return {episode_return:g}, {steps} steps so far", flush=True)
    result = {
        **result_header(args.checkpoint, scorer.step, args.act, returns),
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
    print_result(result)


if __name__ == "__main__":
    main()
