"""The Ray backend against the local one: self-play games/s and learner steps/s of a whole run.

For each config, trains with `muzero train CONFIG --backend local` and then `--backend ray`, the
same number of self-play actors on each, for `--seconds` of wall time apiece, with both sides
running free (`training.train_ratio = 0`) and no in-training evaluation, so each figure is the
capacity of its side. The rates come from the run's metrics.jsonl, from the first line after
`--warmup` seconds of training to the last, so that starting processes and Ray is not counted.
`ray_over_local_*` is each Ray figure over the local one (the goal: at least 0.9).

Usage: python scripts/bench_backends.py [--configs configs/tictactoe.toml configs/connect_four.toml]
           [--actors N] [--seconds 60] [--warmup 10] [--set KEY=VALUE ...]
The last line of output is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from muzero.benchmarking import print_result, wait_or_stop


def run_rates(
    config: str, backend: str, actors: int, seconds: float, warmup: float, overrides: list[str]
) -> dict[str, float]:
    """Train `config` on `backend` for `seconds`; games/s and steps/s after `warmup` seconds."""
    run_dir = Path(tempfile.mkdtemp(prefix=f"bench-{backend}-")) / "run"
    settings = [
        f"selfplay.num_actors={actors}",
        "training.train_ratio=0",
        "training.training_steps=100000000",
        "training.log_interval_seconds=1",
        "evaluation.games=0",
        *overrides,
    ]
    command = [sys.executable, "-m", "muzero.cli", "train", config, "--run-dir", str(run_dir)]
    command += ["--backend", backend]
    for item in settings:
        command += ["--set", item]
    print("running:", " ".join(command), file=sys.stderr)
    wait_or_stop(subprocess.Popen(command), run_dir, seconds)
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    rows = [r for r in rows if "games" in r]
    started = next(r["time"] for r in rows if r["step"] > 0 and r["games"] > 0)
    timed = [r for r in rows if r["time"] >= started + warmup]
    if len(timed) < 2:
        raise SystemExit(f"{config} on {backend}: under 2 log lines after the warm-up; run longer")
    first, last = timed[0], timed[-1]
    elapsed = last["time"] - first["time"]
    return {
        "games_per_s": (last["games"] - first["games"]) / elapsed,
        "steps_per_s": (last["step"] - first["step"]) / elapsed,
        "seconds": elapsed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--configs", nargs="+", default=["configs/tictactoe.toml", "configs/connect_four.toml"]
    )
    parser.add_argument(
        "--actors", type=int, default=0, help="self-play actors on both backends (0: cores - 1)"
    )
    parser.add_argument("--seconds", type=float, default=60.0, help="wall time of each run")
    parser.add_argument("--warmup", type=float, default=10.0, help="training seconds not timed")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    actors = args.actors or max(1, (os.cpu_count() or 2) - 1)
    result: dict[str, object] = {"actors": actors, "seconds": args.seconds}
    for config in args.configs:
        name = Path(config).stem
        rates = {
            backend: run_rates(config, backend, actors, args.seconds, args.warmup, args.set)
            for backend in ("local", "ray")
        }
        for backend, row in rates.items():
            for key, value in row.items():
                result[f"{name}_{backend}_{key}"] = round(value, 2)
        for key in ("games_per_s", "steps_per_s"):
            ratio = rates["ray"][key] / max(rates["local"][key], 1e-9)
            result[f"{name}_ray_over_local_{key}"] = round(ratio, 3)
        print(json.dumps({k: v for k, v in result.items() if k.startswith(name)}), file=sys.stderr)
    print_result(result)


if __name__ == "__main__":
    main()
