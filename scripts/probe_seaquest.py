"""Where a MinAtar Seaquest checkpoint plays, how its episodes end, and whether it shoots.

Plays `--episodes` episodes with the checkpoint (`--act search` by default, `raw` for f's policy,
`q` for the model's one-step Q) and reads MinAtar's game state at every step:

- `end_causes`: how the episodes ended: "hit" (an enemy, or an enemy sub's bullet), "oxygen"
  (it ran out), "surfaced" (came up without a diver, which MinAtar ends the episode for) or
  "truncated" (the config's `max_moves`);
- `row_share` [9]: the share of steps with the sub in each row (0 is the surface), and
  `action_share` [A]: of the moves played;
- `divers_per_episode` and `surfacings_per_episode`: divers picked up and refills of oxygen;
- at every state under the surface where the sub can fire (its shot timer is 0), whether
  firing now pays: a copy of the game (its random state too, so the same spawns) fired and then
  waited `--horizon` frames earns more than a copy that only waited. `shootable` counts those
  states, `fire_rate_shootable` and `fire_rate_other` how often the acting policy fired there
  and elsewhere, `q_fire_gain_shootable` / `_other` the mean one-step Q(fire) - Q(no-op) and
  `fire_q_auc` how often that gain ranks a shootable state above another one (0.5: the model
  does not see the shot).

A scripted player that moves to the nearest enemy's row, faces it and fires, and never surfaces,
scored 9 in each of 20 episodes here (sticky actions off); DQN's ~20 at 5M frames needs more
than one tank of oxygen, so the two skills to read here are shooting in the enemy's row and
surfacing. MinAtar has no time limit, so episodes are cut at `--max-moves` (the config's
`game.max_moves` by default): a sub that idles at the surface is never hit.

Usage: python scripts/probe_seaquest.py CHECKPOINT [--episodes 10] [--act search|raw|q]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import copy
from collections import Counter

import numpy as np
from benchlib import print_result
from probe_fatal_actions import ModelScorer, choose_action, rank_auc, result_header

from muzero.runtime import configure_torch

ROWS = 9  # the sub moves in rows 0 (the surface) to 8


def waited_rewards(game, first: int, wait: int, horizon: int) -> float:
    """Reward a copy of the MinAtar Seaquest `game` (its Env) earns over `horizon` frames that
    play the game action `first` and then `wait`; the game itself is left as it was."""
    trial = copy.deepcopy(game)
    total = 0.0
    for i in range(horizon):
        reward, terminal = trial.act(first if i == 0 else wait)
        total += reward
        if terminal:
            break
    return total


def fire_pays(game, horizon: int) -> bool:
    """Whether firing now earns more over `horizon` frames than waiting (no-op) does."""
    fire, noop = game.action_map.index("f"), game.action_map.index("n")
    return waited_rewards(game, fire, noop, horizon) > waited_rewards(game, noop, noop, horizon)


def end_cause(game, truncated: bool) -> str:
    """How an episode that has just ended ended, from the game's state after its last step."""
    if truncated and not game.terminal:
        return "truncated"
    if game.sub_y == 0:
        return "surfaced"  # enemies never reach row 0: up without a diver
    return "oxygen" if game.oxygen <= 0 else "hit"


def fire_summary(
    shootable: np.ndarray, fired: np.ndarray, gain: np.ndarray
) -> dict[str, float | int | None]:
    """Fire rates and Q(fire) - Q(no-op) at the ready states [N]: `shootable` (bool), `fired`
    (bool, the policy's move) and `gain` (float); None where a group is empty."""

    def mean(x: np.ndarray) -> float | None:
        return round(float(x.mean()), 4) if x.size else None

    both = shootable.any() and (~shootable).any()
    return {
        "ready_states": int(shootable.size),
        "shootable": int(shootable.sum()),
        "fire_rate_shootable": mean(fired[shootable]),
        "fire_rate_other": mean(fired[~shootable]),
        "q_fire_gain_shootable": mean(gain[shootable]),
        "q_fire_gain_other": mean(gain[~shootable]),
        "fire_q_auc": round(rank_auc(gain[~shootable], gain[shootable]), 4) if both else None,
    }


def main() -> None:
    """Parse arguments, play the episodes and print the probe's figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--act", choices=("raw", "q", "search"), default="search")
    parser.add_argument("--horizon", type=int, default=10, help="frames a shot is given to hit")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-moves", type=int, help="default: the config's game.max_moves")
    args = parser.parse_args()
    configure_torch()
    scorer = ModelScorer(args.checkpoint)
    name = scorer.game.name
    if not name.startswith("MinAtar/Seaquest"):
        raise SystemExit(f"{args.checkpoint}: a {name} checkpoint; this probe needs Seaquest")
    import gymnasium
    import minatar.gym

    minatar.gym.register_envs()
    env = gymnasium.make(name, sticky_action_prob=scorer.game.sticky_action_prob)
    max_moves = args.max_moves or scorer.game.max_moves or 100_000  # the adapter's default
    base = env.unwrapped
    moves = [base.game.env.action_map[a] for a in base.action_set]  # 'n', 'l', 'u', ...
    fire, noop = moves.index("f"), moves.index("n")
    rows = np.zeros(ROWS, np.int64)
    actions = np.zeros(len(moves), np.int64)
    shootable, fired, gain = [], [], []
    ends: Counter[str] = Counter()
    returns, lengths, divers, surfacings = [], [], 0, 0
    game = base.game.env  # MinAtar steps and resets this one Env in place
    for episode in range(args.episodes):
        observation, _ = env.reset(seed=args.seed + episode)
        scorer.reset()
        done, episode_return, length = False, 0.0, 0
        while not done:
            logits, q = scorer.scores(np.asarray(observation))
            action = choose_action(scorer, args.act, logits, q)
            scorer.record_action(action)
            # Enemies keep to rows 1-8, so a shot from the surface never hits.
            if game.shot_timer == 0 and game.sub_y > 0:
                shootable.append(fire_pays(game, args.horizon))
                fired.append(action == fire)
                gain.append(float(q[fire] - q[noop]))
            rows[game.sub_y] += 1
            actions[action] += 1
            count_before, surface_before = game.diver_count, game.surface
            observation, reward, terminated, truncated, _ = env.step(action)
            # A refill takes one diver away; a pick-up adds one.
            refilled = game.surface and not surface_before and not game.terminal
            surfacings += int(refilled)
            divers += max(0, game.diver_count - count_before + int(refilled))
            episode_return += float(reward)
            length += 1
            truncated = truncated or length >= max_moves
            done = terminated or truncated
        ends[end_cause(game, truncated)] += 1
        returns.append(episode_return)
        lengths.append(length)
        print(f"episode {episode}: return {episode_return:g}, {length} steps", flush=True)
    result = {
        **result_header(args.checkpoint, scorer.step, args.act, returns),
        "mean_length": float(np.mean(lengths)),
        "end_causes": dict(ends),
        "divers_per_episode": divers / args.episodes,
        "surfacings_per_episode": surfacings / args.episodes,
        "row_share": [round(float(x), 4) for x in rows / rows.sum()],
        "action_share": {
            move: round(float(share), 4)
            for move, share in zip(moves, actions / actions.sum(), strict=True)
        },
        **fire_summary(np.array(shootable, bool), np.array(fired, bool), np.array(gain)),
    }
    print_result(result)


if __name__ == "__main__":
    main()
