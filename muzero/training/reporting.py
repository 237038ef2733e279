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


class WaitShares:
    """The shares of wall time each side of an asynchronous run waited on the other.

    The learner waits when it is ahead of the data (`training.train_ratio`, or too few positions
    yet); self-play waits when the learner lags the ratio (`selfplay_should_wait`), which the
    learner sees from the same status the actors read. A side that waits much is not what bounds
    the run: the other one is.
    """

    def __init__(self) -> None:
        self.last = self.start = time.perf_counter()
        self.learner = self.selfplay = 0.0

    def tick(self, learner_waiting: bool, selfplay_waiting: bool) -> None:
        """Charge the time since the last tick to the sides that were waiting through it."""
        now = time.perf_counter()
        elapsed, self.last = now - self.last, now
        self.learner += elapsed * learner_waiting
        self.selfplay += elapsed * selfplay_waiting

    def shares(self) -> dict[str, float]:
        """{"learner_wait", "selfplay_wait"} in [0, 1] since the last call (empty before any
        tick), and start a new interval."""
        span = self.last - self.start
        shares = {}
        if span > 0:
            shares = {"learner_wait": self.learner / span, "selfplay_wait": self.selfplay / span}
        self.start = self.last
        self.learner = self.selfplay = 0.0
        return shares


def format_waits(shares: dict[str, float]) -> str:
    """The progress line's part for `WaitShares.shares()`; empty without them."""
    if not shares:
        return ""
    return (
        f" | waiting: learner {shares['learner_wait']:.0%} self-play {shares['selfplay_wait']:.0%}"
    )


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
