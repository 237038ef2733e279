"""Polyak averaging: an exponential moving average of the learner's weights, for evaluation.

The greedy score of consecutive MinAtar checkpoints swings by more than its noise (Asterix:
9.5 to 18.5 over 100 episodes each, 5,000 steps apart; docs/design.md); the average of the
recent weights plays more evenly. Self-play keeps the live weights, so the data and the
training are the same with or without an average.

After t updates with decay d the average is the weighted mean

    theta_bar_t = sum_i d^(t - i) theta_i / sum_i d^(t - i),    i = 1..t,

so it has no start-up bias towards the initial weights: each update moves it towards theta_t by
rate_t = (1 - d) / (1 - d^t), which is 1 at the first update and tends to 1 - d.
"""

from __future__ import annotations

import torch


def average_rate(decay: float, updates: int) -> float:
    """The weight of the newest iterate in the average after `updates` updates (>= 1)."""
    return (1.0 - decay) / (1.0 - decay**updates)


class WeightAverage:
    """The bias-corrected exponential moving average of a network's state (weights and buffers).

    Floating-point entries are averaged; integer buffers (batch norm's step count) are copied.
    """

    def __init__(self, network: torch.nn.Module, decay: float):
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay must be in [0, 1), got {decay}")
        self.decay = decay
        self.updates = 0
        self.state = {k: v.detach().clone() for k, v in network.state_dict().items()}

    @torch.no_grad()
    def update(self, network: torch.nn.Module) -> None:
        """Fold the network's current state into the average."""
        self.updates += 1
        rate = average_rate(self.decay, self.updates)
        for key, value in network.state_dict().items():
            average = self.state[key]
            if average.is_floating_point():
                average.lerp_(value, rate)
            else:
                average.copy_(value)

    def state_dict(self) -> dict:
        """The averaged state and the update count, as a checkpoint stores them."""
        return {"model": self.state, "updates": self.updates, "decay": self.decay}

    def load_state_dict(self, saved: dict) -> None:
        """Restore what `state_dict` saved; a resumed run goes on averaging from there."""
        missing = set(self.state) - set(saved["model"])
        if missing:
            raise KeyError(f"averaged weights lack {sorted(missing)[:3]}")
        for key, average in self.state.items():
            average.copy_(saved["model"][key])
        self.updates = int(saved["updates"])
