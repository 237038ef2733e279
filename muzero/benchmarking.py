"""What the benchmarks in scripts/ share: train with the real CLI for a wall-time budget, find
the first checkpoint that reached a target, and say on which machine a figure was measured.

Every benchmark prints its result as one JSON object on its last line (`print_result`), with the
machine beside the figures.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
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

    A SIGTERM or Ctrl-C of the benchmark stops the training the same way before exiting, so that
    killing the benchmark's process alone does not leave the learner and its actors running.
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


def first_at_cap(
    checkpoints: list[tuple[float, Path]], score: Callable[[Path], dict], label: str = ""
) -> tuple[list[dict], dict | None]:
    """Score (seconds, path) checkpoints in order until the first whose row says
    `all_reach_500`; return the rows scored (each with its seconds) and that first row, or None.

    Each row is also logged to stderr as a JSON line, with `weights: label` when a label is given.
    """
    rows = []
    for seconds, path in checkpoints:
        row = score(path) | {"seconds": round(seconds, 1)}
        rows.append(row)
        print(json.dumps(row | ({"weights": label} if label else {})), file=sys.stderr)
        if row.get("all_reach_500"):
            return rows, row  # later checkpoints cannot make the time to the cap earlier
    return rows, None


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


def rate_per_second(work: Callable[[], int], seconds: float, repeats: int, count: int = 0) -> float:
    """The median over `repeats` runs of the units per second `work()` returns (each call its
    number of units), a run lasting about `seconds`, or `count` units where `count` > 0."""
    rates = []
    for _ in range(repeats):
        done, start = 0, time.perf_counter()
        while done < count if count else time.perf_counter() - start < seconds:
            done += work()
        rates.append(done / (time.perf_counter() - start))
    return statistics.median(rates)


def print_result(result: dict) -> None:
    """Print a benchmark's result as its last line of output: one JSON object, with `machine`."""
    print(json.dumps({**result, "machine": machine_info()}))
