"""The league: a round robin of a run's checkpoints and anchors, cached and rated."""

import json
from pathlib import Path

import numpy as np

from muzero.cli import main
from muzero.evaluation.league import LeagueSettings, run_league
from tests.evaluation.checkpoints import write_checkpoint


def test_league_caches_results_and_plays_only_new_pairs(run_dir):
    settings = LeagueSettings(games=2, num_simulations=4, sample_moves=1, seed=0)
    first = run_league(run_dir, ["random", "perfect"], settings)
    # Players: random, perfect and two checkpoints: 6 pairs, 2 seats, 2 games.
    assert first.played == 6 * 2 * 2
    assert set(first.players) == {
        "random",
        "perfect",
        "checkpoint-00000100.pt",
        "checkpoint-00000200.pt",
    }
    assert first.ratings.elo[first.players.index("random")] == 0.0
    assert first.ratings.elo[first.players.index("perfect")] > 0
    again = run_league(run_dir, ["random", "perfect"], settings)
    assert again.played == 0
    np.testing.assert_allclose(again.ratings.elo, first.ratings.elo)
    write_checkpoint(run_dir / "checkpoints", 300, seed=5)
    third = run_league(run_dir, ["random", "perfect"], settings)
    assert third.played == 4 * 2 * 2  # only the new checkpoint's pairs
    assert "checkpoint-00000300.pt" in third.table()


def test_cli_league_writes_a_plot(run_dir, capsys):
    assert main(["league", str(run_dir), "--games", "2", "--anchors", "random", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert Path(out["plot"]).stat().st_size > 1000
    assert {p["name"] for p in out["players"]} >= {"random", "checkpoint-00000200.pt"}
    assert main(["league", str(run_dir / "missing")]) == 2
    assert "no checkpoints/ folder" in capsys.readouterr().err
