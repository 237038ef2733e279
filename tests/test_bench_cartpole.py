"""scripts/bench_cartpole.py: the first checkpoint whose greedy episodes all reach the cap."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent.parent / "scripts"))
from bench_cartpole import first_at_cap  # noqa: E402


def scorer(results: dict[str, bool], scored: list[str]):
    def score(path: Path) -> dict:
        scored.append(path.name)
        return {"step": int(path.name), "all_reach_500": results[path.name]}

    return score


def test_scoring_stops_at_the_first_checkpoint_at_the_cap_and_keeps_its_seconds(capsys):
    scored: list[str] = []
    score = scorer({"0": False, "250": True, "500": True}, scored)
    checkpoints = [(1.04, Path("0")), (2.26, Path("250")), (3.5, Path("500"))]
    rows, hit = first_at_cap(checkpoints, score, "live")
    assert scored == ["0", "250"]  # a later checkpoint cannot make seconds_to_500 earlier
    assert hit == {"step": 250, "all_reach_500": True, "seconds": 2.3}
    assert [r["seconds"] for r in rows] == [1.0, 2.3]
    logged = [json.loads(line) for line in capsys.readouterr().err.splitlines()]
    assert [(r["step"], r["weights"]) for r in logged] == [(0, "live"), (250, "live")]


def test_no_checkpoint_at_the_cap_scores_them_all_and_gives_none(capsys):
    scored: list[str] = []
    score = scorer({"0": False, "250": False}, scored)
    rows, hit = first_at_cap([(1.0, Path("0")), (2.0, Path("250"))], score)
    assert hit is None and scored == ["0", "250"] and len(rows) == 2
    assert all("weights" not in json.loads(line) for line in capsys.readouterr().err.splitlines())
