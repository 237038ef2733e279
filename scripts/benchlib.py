"""Shared pieces of the training benchmarks: train with the real CLI for a wall-time budget.

Imported by the bench_*.py scripts beside it (a script's own folder is on sys.path).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def train_for(
    config: str, max_seconds: float, run_dir: Path | None, sync: bool, overrides: list[str]
) -> tuple[Path, float, float]:
    """Run `muzero train CONFIG` for at most `max_seconds`, then stop it the run's own way.

    Returns (run directory, start time, training seconds). Stopping touches the run's STOP file,
    so the learner writes its final checkpoint and the actors close their files.
    """
    run_dir = run_dir or Path(tempfile.mkdtemp(prefix="bench-")) / "run"
    command = [sys.executable, "-m", "muzero.cli", "train", config, "--run-dir", str(run_dir)]
    command += ["--sync"] if sync else []
    for item in overrides:
        command += ["--set", item]
    print("running:", " ".join(command), file=sys.stderr)
    start = time.time()
    process = subprocess.Popen(command)
    try:
        process.wait(timeout=max_seconds)
    except subprocess.TimeoutExpired:
        (run_dir / "STOP").touch()
        process.wait(timeout=300)
    if process.returncode not in (0, None):
        raise SystemExit(f"training exited with status {process.returncode}")
    return run_dir, start, time.time() - start


def checkpoints_with_times(run_dir: Path, start: float) -> list[tuple[float, Path]]:
    """(seconds since start, path) of every checkpoint, by its file's modification time."""
    paths = sorted(
        (run_dir / "checkpoints").glob("checkpoint-*.pt"), key=lambda p: int(p.stem.split("-")[-1])
    )
    return [(os.path.getmtime(p) - start, p) for p in paths]
