"""`muzero league RUN_DIR`: a round robin among a run's checkpoints and fixed anchors, rated.

Every pair of players meets `games` times in each seat. Results are cached in
`RUN_DIR/league/results.json` under a key naming both players and the match settings, so a
second call after more checkpoints appeared plays only the new pairs. Ratings are fitted by
Bradley-Terry maximum likelihood (`muzero.evaluation.ratings`), with the `random` anchor at 0 Elo.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from muzero.checkpoint import CheckpointError
from muzero.evaluation.agent import load_agent
from muzero.evaluation.matches import OpponentPlayer, Player, SearchPlayer, game_seed, play_games
from muzero.evaluation.ratings import PairResult, Ratings, fit_bradley_terry

_STEP = re.compile(r"checkpoint-(\d+)\.pt$")


@dataclass(frozen=True)
class LeagueSettings:
    """How the league's games are played; part of every cache key."""

    games: int = 20  # per pair and seat
    num_simulations: int | None = None  # None: each checkpoint's own config
    sample_moves: int = 1  # opening moves a checkpoint samples from its search policy
    seed: int = 0

    def key(self) -> str:
        """The settings part of a cache key."""
        return f"g{self.games}-s{self.num_simulations}-m{self.sample_moves}-seed{self.seed}"


def run_checkpoints(run_dir: Path, max_checkpoints: int) -> list[tuple[int, Path]]:
    """(step, path) of up to `max_checkpoints` of a run's checkpoints, evenly spaced, last kept."""
    directory = run_dir / "checkpoints"
    if not directory.is_dir():
        raise CheckpointError(f"{run_dir}: no checkpoints/ folder; is it a run directory?")
    found = sorted((int(m.group(1)), p) for p in directory.iterdir() if (m := _STEP.search(p.name)))
    if not found:
        raise CheckpointError(f"{directory}: no checkpoint-<step>.pt files")
    if max_checkpoints > 0 and len(found) > max_checkpoints:
        picks = np.unique(np.linspace(0, len(found) - 1, max_checkpoints).round().astype(int))
        found = [found[i] for i in picks]
    return found


class ResultCache:
    """Pair results on disk, keyed by players and settings; written atomically after each pair."""

    def __init__(self, path: Path) -> None:
        """Load the cache at `path`, or start an empty one."""
        self.path = path
        self.entries: dict[str, list[int]] = {}
        if path.exists():
            try:
                self.entries = json.loads(path.read_text())
            except json.JSONDecodeError as e:
                raise CheckpointError(f"{path}: damaged league cache ({e}); delete it") from None

    def get(self, key: str) -> list[int] | None:
        """[first wins, draws, second wins] for a key, if played."""
        return self.entries.get(key)

    def put(self, key: str, value: list[int]) -> None:
        """Store one result and rewrite the file."""
        self.entries[key] = value
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.entries, indent=1, sort_keys=True))
        os.replace(tmp, self.path)


@dataclass
class LeagueResult:
    """The players, their steps (None for anchors), all pair results and the fitted ratings."""

    players: list[str]
    steps: dict[str, int | None]
    results: list[PairResult]
    ratings: Ratings
    played: int  # games played by this call (the rest came from the cache)

    def table(self) -> str:
        """Players by rating: Elo, its standard error, step and games."""
        games = dict.fromkeys(self.players, 0)
        for r in self.results:
            games[r.first] += r.games
            games[r.second] += r.games
        rows = [f"{'player':<28}{'step':>9}{'elo':>8}{'+-':>6}{'games':>7}"]
        order = np.argsort(-self.ratings.elo, kind="stable")
        for i in order:
            name = self.ratings.players[i]
            step = self.steps.get(name)
            rows.append(
                f"{name:<28}{'-' if step is None else step:>9}{self.ratings.elo[i]:>8.0f}"
                f"{self.ratings.stderr[i]:>6.0f}{games[name]:>7}"
            )
        rows.append(f"Bradley-Terry ratings, {self.ratings.anchor} = 0; +- is one standard error")
        return "\n".join(rows)

    def as_dict(self) -> dict:
        """JSON-ready players with step, elo and stderr."""
        rated = self.ratings.as_dict()
        return {
            "anchor": self.ratings.anchor,
            "players": [
                {"name": p, "step": self.steps.get(p), "elo": rated[p][0], "stderr": rated[p][1]}
                for p in self.players
            ],
            "games_played": self.played,
        }


def run_league(
    run_dir: str | Path,
    anchors: list[str],
    settings: LeagueSettings,
    max_checkpoints: int = 8,
    progress: Callable[[str], None] | None = None,
) -> LeagueResult:
    """Play every missing pair of (anchors + checkpoints) and fit ratings."""
    run_dir = Path(run_dir)
    checkpoints = run_checkpoints(run_dir, max_checkpoints)
    agents = {p.name: load_agent(p) for _, p in checkpoints}
    game = next(iter(agents.values())).game
    if "random" not in anchors:
        anchors = ["random", *anchors]
    players: dict[str, Player] = {a: OpponentPlayer(a, game) for a in anchors}
    steps: dict[str, int | None] = dict.fromkeys(anchors)
    for step, path in checkpoints:
        agent = agents[path.name]
        if agent.game != game:
            raise CheckpointError(f"{path}: a {agent.game} checkpoint in a {game} run")
        players[path.name] = SearchPlayer(
            agent.search, path.name, settings.num_simulations, settings.sample_moves
        )
        steps[path.name] = step
    names = list(players)
    cache = ResultCache(run_dir / "league" / "results.json")
    results, played = [], 0
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    for n, (a, b) in enumerate(pairs):
        for first, second in ((a, b), (b, a)):
            key = f"{first}|{second}|{settings.key()}"
            counts = cache.get(key)
            if counts is None:
                seed = game_seed(settings.seed, names.index(first), names.index(second))
                out = play_games(game, players[first], players[second], settings.games, seed)
                counts = [int((out > 0).sum()), int((out == 0).sum()), int((out < 0).sum())]
                cache.put(key, counts)
                played += settings.games
            results.append(PairResult(first, second, *counts))
        if progress is not None:
            progress(f"pair {n + 1}/{len(pairs)}: {a} vs {b}")
    ratings = fit_bradley_terry(results, anchor="random", players=names)
    return LeagueResult(names, steps, results, ratings, played)


def plot_league(result: LeagueResult, path: str | Path, title: str = "") -> None:
    """A PNG of checkpoint rating against training step, anchors as horizontal lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rated = result.ratings.as_dict()
    ckpts = [(s, p) for p, s in result.steps.items() if s is not None]
    ckpts.sort()
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=120)
    x = [s for s, _ in ckpts]
    y = [rated[p][0] for _, p in ckpts]
    err = [rated[p][1] for _, p in ckpts]
    ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label="checkpoints")
    for i, (name, step) in enumerate(result.steps.items()):
        if step is None:
            ax.axhline(rated[name][0], ls="--", lw=1, color=f"C{i + 1}", label=name)
    ax.set_xlabel("training step")
    ax.set_ylabel(f"Elo ({result.ratings.anchor} = 0)")
    ax.set_title(title or "league ratings")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
