"""The MinAtar paper's DQN, run for a wall-time budget on this machine: the yardstick for MuZero.

Issue 6's MinAtar target compares MuZero after 60 minutes here with DQN after 5 million frames
(Young & Tian 2019, read off their plot). This script measures what that DQN itself reaches in
the same wall time on the same machine, so that the two can also be compared at equal compute.
It is a benchmark tool, not part of the library, and follows the paper's settings:

- network: one 3x3 conv of 16 planes (no padding), ReLU, a linear layer of 128, ReLU, Q(s, .);
- replay of 100k transitions, batch 32, one update per frame, 5k random frames first;
- target network copied every 1,000 updates; Huber loss; gamma 0.99;
- centred RMSprop (lr 0.00025, squared-gradient momentum 0.95, epsilon 0.01);
- epsilon-greedy, 1.0 -> 0.1 linearly over the first 100k frames after the random start;
- sticky actions 0.1 and the full action set (MinAtar `-v0`).

The paper's curves are the returns of its training episodes (epsilon 0.1); `training_return`
is that, the mean of the last `--window` training episodes. `final_mean_return` is the last
network's greedy return (epsilon 0, sticky actions still on) over `--episodes` episodes, the
measure bench_minatar.py reports for MuZero.

Usage: python scripts/bench_dqn_minatar.py GAME [--minutes 60] [--threads 1] [--save PATH]
    GAME: breakout, asterix, freeway, seaquest, space_invaders
Progress and curve points go to stdout as JSON lines; the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from bench_minatar import DQN_5M, GAMES
from benchlib import print_result
from torch import nn

from games.gym_env import make_minatar_env
from muzero.config import GameConfig, load_config

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def game_config(game: str) -> GameConfig:
    """The [game] table of configs/minatar_<game>.toml: the env id, sticky actions, move cap."""
    return load_config(CONFIGS / f"minatar_{game}.toml").game


def to_planes(observation: np.ndarray) -> np.ndarray:
    """MinAtar's bool [10, 10, C] frame as uint8 [C, 10, 10]."""
    return np.ascontiguousarray(np.moveaxis(observation, -1, 0), dtype=np.uint8)


class QNetwork(nn.Module):
    """The MinAtar paper's DQN: [B, C, 10, 10] -> Q values [B, num_actions]."""

    def __init__(self, channels: int, num_actions: int):
        super().__init__()
        self.conv = nn.Conv2d(channels, 16, kernel_size=3)
        self.hidden = nn.Linear(16 * 8 * 8, 128)
        self.q = nn.Linear(128, num_actions)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = torch.relu(self.conv(x))
        return self.q(torch.relu(self.hidden(x.flatten(1))))


class Replay:
    """A ring buffer of transitions (s, a, r, s', terminal) as preallocated arrays."""

    def __init__(self, capacity: int, shape: tuple[int, ...]):
        self.obs = np.zeros((capacity, *shape), np.uint8)
        self.next_obs = np.zeros((capacity, *shape), np.uint8)
        self.action = np.zeros(capacity, np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.terminal = np.zeros(capacity, np.float32)
        self.capacity, self.size, self.cursor = capacity, 0, 0

    def add(self, obs, action, reward, next_obs, terminal) -> None:
        i = self.cursor
        self.obs[i], self.action[i], self.reward[i] = obs, action, reward
        self.next_obs[i], self.terminal[i] = next_obs, terminal
        self.cursor = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, rng: np.random.Generator, batch_size: int) -> tuple[torch.Tensor, ...]:
        """A uniform batch: obs [B, C, 10, 10], action [B], reward [B], next obs, terminal [B]."""
        i = rng.integers(0, self.size, batch_size)
        return (
            torch.from_numpy(self.obs[i]).float(),
            torch.from_numpy(self.action[i]),
            torch.from_numpy(self.reward[i]),
            torch.from_numpy(self.next_obs[i]).float(),
            torch.from_numpy(self.terminal[i]),
        )


def epsilon_at(frame: int, replay_start: int, anneal_frames: int, final: float) -> float:
    """1 during the random start, then linear to `final` over `anneal_frames`, then `final`."""
    if frame < replay_start:
        return 1.0
    return max(final, 1.0 - (1.0 - final) * (frame - replay_start) / anneal_frames)


def td_targets(
    reward: torch.Tensor, terminal: torch.Tensor, next_q: torch.Tensor, gamma: float
) -> torch.Tensor:
    """One-step Q-learning targets r + gamma * max_a Q'(s', a), no bootstrap past a terminal.

    reward, terminal: [B]; next_q: the target network's [B, num_actions] at s'. Returns [B].
    """
    return reward + gamma * (1.0 - terminal) * next_q.max(1).values


def greedy_returns(
    net: QNetwork, env_id: str, episodes: int, sticky: float, seed: int, max_moves: int
) -> list[float]:
    """Returns of `episodes` episodes acting argmax Q (sticky actions still apply)."""
    env = make_minatar_env(env_id, sticky)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done, moves = 0.0, False, 0
        while not done and moves < max_moves:
            with torch.inference_mode():
                q = net(torch.from_numpy(to_planes(obs)).float()[None])
            obs, reward, terminated, truncated, _ = env.step(int(q.argmax()))
            total += float(reward)
            done = terminated or truncated
            moves += 1
        returns.append(total)
    return returns


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("game", choices=GAMES)
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--max-frames", type=int, default=5_000_000)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--episodes", type=int, default=30, help="greedy episodes at the end")
    parser.add_argument("--window", type=int, default=100, help="training episodes averaged")
    parser.add_argument("--sticky", type=float, default=None, help="default: the game's config")
    parser.add_argument("--max-moves", type=int, default=None, help="default: the game's config")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--log-seconds", type=float, default=60.0)
    parser.add_argument(
        "--save", default=None, metavar="PATH", help="save the last Q-network's weights here"
    )
    args = parser.parse_args()
    settings = game_config(args.game)
    sticky = settings.sticky_action_prob if args.sticky is None else args.sticky
    max_moves = settings.max_moves if args.max_moves is None else args.max_moves

    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    batch_size, gamma, replay_start, anneal, final_eps = 32, 0.99, 5_000, 100_000, 0.1

    env = make_minatar_env(settings.name, sticky)
    obs, _ = env.reset(seed=args.seed)
    obs = to_planes(obs)
    num_actions = int(env.action_space.n)
    net = QNetwork(obs.shape[0], num_actions)
    target = QNetwork(obs.shape[0], num_actions)
    target.load_state_dict(net.state_dict())
    optimizer = torch.optim.RMSprop(
        net.parameters(), lr=0.00025, alpha=0.95, eps=0.01, centered=True
    )
    replay = Replay(100_000, obs.shape)

    start = time.time()
    deadline, next_log = start + 60 * args.minutes, start + args.log_seconds
    recent: deque[float] = deque(maxlen=args.window)
    episode_return, moves, updates, episodes = 0.0, 0, 0, 0
    frame = 0
    while frame < args.max_frames and time.time() < deadline:
        eps = epsilon_at(frame, replay_start, anneal, final_eps)
        if rng.random() < eps:
            action = int(rng.integers(num_actions))
        else:
            with torch.inference_mode():
                action = int(net(torch.from_numpy(obs).float()[None]).argmax())
        next_obs, reward, terminated, truncated, _ = env.step(action)
        next_obs = to_planes(next_obs)
        moves += 1
        truncated = truncated or moves >= max_moves
        replay.add(obs, action, reward, next_obs, float(terminated))
        episode_return += float(reward)
        frame += 1
        if terminated or truncated:
            recent.append(episode_return)
            episodes += 1
            episode_return, moves = 0.0, 0
            next_obs, _ = env.reset()
            next_obs = to_planes(next_obs)
        obs = next_obs

        if frame >= replay_start:
            s, a, r, s2, term = replay.sample(rng, batch_size)
            with torch.no_grad():
                y = td_targets(r, term, target(s2), gamma)
            q = net(s).gather(1, a[:, None]).squeeze(1)
            loss = nn.functional.smooth_l1_loss(q, y)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            updates += 1
            if updates % 1_000 == 0:
                target.load_state_dict(net.state_dict())

        if time.time() >= next_log:
            next_log += args.log_seconds
            point = {
                "seconds": round(time.time() - start, 1),
                "frames": frame,
                "updates": updates,
                "episodes": episodes,
                "training_return": round(float(np.mean(recent)), 3) if recent else None,
                "epsilon": round(eps, 3),
            }
            print(json.dumps(point), flush=True)

    seconds = time.time() - start
    if args.save:
        torch.save({"game": args.game, "state_dict": net.state_dict()}, args.save)
    returns = greedy_returns(
        net, settings.name, args.episodes, sticky, args.seed + 10_000, max_moves
    )
    print_result(
        {
            "game": args.game,
            "minutes": args.minutes,
            "seconds": round(seconds, 1),
            "frames": frame,
            "updates": updates,
            "frames_per_second": round(frame / seconds, 1),
            "threads": args.threads,
            "training_episodes": episodes,
            "training_return": round(float(np.mean(recent)), 3) if recent else None,
            "final_mean_return": round(float(np.mean(returns)), 3),
            "final_std_return": round(float(np.std(returns)), 3),
            "eval_episodes": args.episodes,
            "dqn_5m_frames": DQN_5M[args.game],
        }
    )


if __name__ == "__main__":
    main()
