"""What a run reports as it trains: the live progress line, metrics.jsonl and TensorBoard."""

from __future__ import annotations

import json
import sys
import time
from typing import TextIO

from muzero.training.rundir import RunPaths


class MetricsLog:
    """Appends metrics to metrics.jsonl and, when tensorboard is installed, to TensorBoard."""

    def __init__(self, paths: RunPaths):
        self.file = open(paths.metrics, "a")  # noqa: SIM115 - closed in close()
        self.writer = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(paths.root / "tensorboard"))
        except ImportError:
            pass

    def log(self, step: int, values: dict[str, float]) -> None:
        """Record one set of scalars at a training step."""
        self.file.write(json.dumps({"step": step, "time": time.time(), **values}) + "\n")
        self.file.flush()
        if self.writer is not None:
            for key, value in values.items():
                if isinstance(value, (int, float)):
                    self.writer.add_scalar(key, value, step)

    def close(self) -> None:
        """Flush and close both sinks."""
        self.file.close()
        if self.writer is not None:
            self.writer.close()


class Progress:
    """A live one-line progress report, printed at most every `interval` seconds."""

    def __init__(self, interval: float, total_steps: int, stream: TextIO | None = None):
        self.interval = interval
        self.total = total_steps
        self.stream = stream  # None: sys.stderr as it is at each report, not at import
        self.start = time.time()
        self.last = 0.0
        self.last_step = 0
        self.last_games = 0
        self.last_time = self.start

    def due(self) -> bool:
        """Whether a report is due."""
        return time.time() - self.last >= self.interval

    def report(
        self, step: int, games_seen: int, positions: int, losses: dict[str, float], extra: str = ""
    ) -> dict[str, float]:
        """Print one progress line; return the rates it computed."""
        now = time.time()
        dt = max(now - self.last_time, 1e-9)
        rates = {
            "steps_per_s": (step - self.last_step) / dt,
            "games_per_s": (games_seen - self.last_games) / dt,
            "elapsed_s": now - self.start,
        }
        if "loss" in losses:
            loss = (
                f"loss {losses['loss']:.4f} (v {losses.get('value_loss', 0):.3f} "
                f"r {losses.get('reward_loss', 0):.3f} p {losses.get('policy_loss', 0):.3f}"
            )
            if "consistency_loss" in losses:
                loss += f" c {losses['consistency_loss']:.3f}"
            if "termination_loss" in losses:
                loss += f" d {losses['termination_loss']:.3f}"
            loss += ")"
        else:
            loss = "loss - (waiting for data)"
        line = (
            f"[{now - self.start:7.1f}s] step {step}/{self.total} | games {games_seen} | "
            f"positions {positions} | {loss} | "
            f"{rates['steps_per_s']:.1f} steps/s {rates['games_per_s']:.1f} games/s{extra}"
        )
        print(line, file=self.stream or sys.stderr, flush=True)
        self.last, self.last_time, self.last_step, self.last_games = now, now, step, games_seen
        return rates
