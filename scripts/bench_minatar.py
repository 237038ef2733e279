"""A MinAtar learning curve: return against environment frames and wall time, JSON lines + PNG.

Trains `configs/minatar_<game>.toml` (the MinAtar paper's settings: sticky actions 0.1, the full
action set of 6) with `muzero train` (asynchronous) for `--minutes`, then reads the run's
metrics: each logged self-play return (the mean of the episodes finished since the previous
log line, acting with search and temperature as in training) becomes one curve point with the
frames received so far and the wall time. The last checkpoint then plays `--episodes` greedy
episodes for `final_mean_return`: with its averaged weights where the run kept them
(`training.ema_decay`), and then with its live weights for `final_live_mean_return`.

Baselines (MinAtar paper, Young & Tian 2019, DQN at 5M frames, read off its plot): Breakout ~10,
Asterix ~17, Freeway ~50, Seaquest ~20, Space Invaders ~44. Uniform random play, measured here
over 100 episodes: 0.5, 0.5, 0.1, 0.1, 3.1.

Usage: python scripts/bench_minatar.py GAME [--minutes 60] [--set KEY=VALUE ...]
    GAME: breakout, asterix, freeway, seaquest, space_invaders
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from muzero.benchmarking import print_result, train_for
from muzero.checkpoint import evaluation_state, latest_checkpoint, load_checkpoint
from muzero.config import load_config
from muzero.environment import build_network, make_game
from muzero.evaluation.matches import evaluate_episodes
from muzero.networks.inference import NetworkSearch
from muzero.runtime import configure_torch

GAMES = ("breakout", "asterix", "freeway", "seaquest", "space_invaders")
DQN_5M = {"breakout": 10, "asterix": 17, "freeway": 50, "seaquest": 20, "space_invaders": 44}


def curve(run_dir: Path, start: float) -> list[dict]:
    """(frames, seconds, return) points from the run's metrics.jsonl."""
    points = []
    for line in (run_dir / "metrics.jsonl").read_text().splitlines():
        m = json.loads(line)
        if "selfplay_return" in m:
            points.append(
                {
                    "frames": m["frames"],
                    "seconds": round(m["time"] - start, 1),
                    "step": m["step"],
                    "return": m["selfplay_return"],
                    "episodes": m["selfplay_episodes"],
                }
            )
        if "eval_mean_return" in m:
            points.append(
                {
                    "seconds": round(m["time"] - start, 1),
                    "step": m["step"],
                    "eval_return": m["eval_mean_return"],
                }
            )
    return points


def plot(points: list[dict], game: str, path: Path) -> None:
    """Return against frames and against minutes, with the DQN baseline."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train = [p for p in points if "return" in p]
    frames = np.array([p["frames"] for p in train])
    seconds = np.array([p["seconds"] for p in train])
    returns = np.array([p["return"] for p in train])
    # Smooth over about 10 log lines: each holds few episodes.
    k = min(10, max(len(returns), 1))
    smooth = np.convolve(returns, np.ones(k) / k, mode="valid") if len(returns) else returns
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, x, label in ((axes[0], frames, "frames"), (axes[1], seconds / 60, "minutes")):
        ax.plot(x, returns, alpha=0.3, label="self-play return")
        if len(smooth):
            ax.plot(x[k - 1 :], smooth, label=f"mean of {k}")
        ax.axhline(DQN_5M[game], color="k", linestyle="--", label="DQN at 5M frames")
        ax.set_xlabel(label)
        ax.set_ylabel("return")
        ax.legend()
    fig.suptitle(f"MinAtar {game}")
    fig.tight_layout()
    fig.savefig(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("game", choices=GAMES)
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--episodes", type=int, default=30, help="final greedy episodes")
    parser.add_argument("--config", default=None, help="default configs/minatar_<game>.toml")
    parser.add_argument("--sync", action="store_true")
    parser.add_argument("--run-dir", type=Path, default=None)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    configure_torch()
    config_path = args.config or f"configs/minatar_{args.game}.toml"
    run_dir, start, train_seconds = train_for(
        config_path,
        args.minutes * 60,
        args.run_dir,
        args.sync,
        ["training.log_interval_seconds=10", *args.set],
    )
    points = curve(run_dir, start)
    for p in points:
        print(json.dumps(p))
    png = run_dir / f"minatar_{args.game}.png"
    plot(points, args.game, png)
    config = load_config(run_dir / "config.toml")
    payload = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))

    def greedy_returns(weights: dict) -> np.ndarray:
        network, _ = build_network(config)
        network.load_state_dict(weights)
        search = NetworkSearch(network, config.search, config.game.discount, two_player=False)
        game = make_game(
            config, num_envs=min(args.episodes, 16), seed=config.seed + 777, evaluation=True
        )
        return evaluate_episodes(search, game, args.episodes, np.random.default_rng(config.seed))

    # The averaged weights where the run kept them (training.ema_decay), and the live ones
    # beside them on the same episode seeds.
    returns = greedy_returns(evaluation_state(payload))
    live = greedy_returns(payload["model"]) if payload.get("average") else None
    train = [p for p in points if "return" in p]
    last = train[-10:]
    result = {
        "game": args.game,
        "config": config.name,
        "train_seconds": round(train_seconds, 1),
        "frames": train[-1]["frames"] if train else 0,
        "final_step": int(payload["step"]),
        "final_mean_return": float(returns.mean()),
        "final_return_std": float(returns.std()),
        "final_averaged": live is not None,
        **(
            {
                "final_live_mean_return": float(live.mean()),
                "final_live_return_std": float(live.std()),
            }
            if live is not None
            else {}
        ),
        "final_selfplay_return": float(np.mean([p["return"] for p in last])) if last else None,
        "dqn_5m_frames": DQN_5M[args.game],
        "png": str(png),
        "run_dir": str(run_dir),
    }
    print_result(result)


if __name__ == "__main__":
    main()
