"""Shared pieces of the benchmarks: train with the real CLI for a wall-time budget, and say on
which machine a figure was measured.

Imported by the bench_*.py scripts beside it (a script's own folder is on sys.path).
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import signal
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
    wait_or_stop(subprocess.Popen(command), run_dir, max_seconds)
    return run_dir, start, time.time() - start


def wait_or_stop(process: subprocess.Popen, run_dir: Path, max_seconds: float) -> None:
    """Wait up to `max_seconds` for the training `process`, then stop it by the run's STOP file.

    A SIGTERM or Ctrl-C of the benchmark stops the training the same way before exiting: a kill
    of the benchmark's process alone (`pkill -f bench_minatar`) used to leave the learner and its
    actors running.
    """

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        try:
            process.wait(timeout=max_seconds)
        except subprocess.TimeoutExpired:
            (run_dir / "STOP").touch()
            process.wait(timeout=300)
    except KeyboardInterrupt:
        (run_dir / "STOP").touch()
        process.wait(timeout=300)
        raise SystemExit(f"interrupted: training stopped; the run is in {run_dir}") from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    if process.returncode not in (0, None):
        raise SystemExit(f"training exited with status {process.returncode}")


def checkpoints_with_times(run_dir: Path, start: float) -> list[tuple[float, Path]]:
    """(seconds since start, path) of every checkpoint, by its file's modification time."""
    paths = sorted(
        (run_dir / "checkpoints").glob("checkpoint-*.pt"), key=lambda p: int(p.stem.split("-")[-1])
    )
    return [(os.path.getmtime(p) - start, p) for p in paths]


# The widest vector extension a CPU offers, best first: conv and matmul speed follow it.
_SIMD_FLAGS = ("avx512f", "avx2", "avx", "asimd", "neon")


def machine_info(cpuinfo: str | None = None) -> dict[str, object]:
    """The machine a figure depends on: CPU model, cores, widest SIMD extension, torch, Python.

    `cpuinfo` is the text of /proc/cpuinfo (read when None; absent off Linux). Two machines of one
    kind can differ by nearly 2x: the connect four learner ran at about 12 steps/s on one 2-core
    machine and at 6.6 on another (AVX2, no AVX-512).
    """
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip().lower(), value.strip())
    flags = set((fields.get("flags") or fields.get("features") or "").split())
    try:
        torch_version = importlib.metadata.version("torch")
    except importlib.metadata.PackageNotFoundError:
        torch_version = None
    return {
        "cpu": fields.get("model name") or platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "simd": next((f for f in _SIMD_FLAGS if f in flags), None),
        "arch": platform.machine(),
        "torch": torch_version,
        "python": platform.python_version(),
    }


def print_result(result: dict) -> None:
    """Print a benchmark's result as its last line of output: one JSON object, with `machine`."""
    print(json.dumps({**result, "machine": machine_info()}))


def read_last_segments(run_dir: str | Path, segments: int) -> tuple[list, int]:
    """(the game records, the number of files) of a run's last `segments` replay segment files;
    each file's problems are printed as warnings, and a run without segments exits."""
    from muzero.replay.store import read_games

    paths = sorted(Path(run_dir, "replay").glob("*.mcap"))[-segments:]
    if not paths:
        raise SystemExit(f"{run_dir}: no segment files under replay/")
    records = []
    for path in paths:
        result = read_games(str(path))
        for problem in result.problems:
            print(f"warning: {problem}")
        records += result.games
    return records, len(paths)
