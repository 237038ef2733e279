"""Per-process torch settings shared by the learner, the actors and the benchmarks."""

from __future__ import annotations

import torch

from muzero.config import ConfigError


def configure_torch(num_threads: int = 1) -> None:
    """One intra-op thread per process (actors and learner share the cores) and denormals flushed.

    Flushing matters: late in training, tiny values in activations and Adam's moments become
    denormal floats, and CPU arithmetic on them is slow. On a tic-tac-toe checkpoint after 15k
    steps a training step ran 4.6x faster with flushing (30 -> 140 steps/s on one core).
    """
    torch.set_num_threads(num_threads)
    torch.set_flush_denormal(True)


def resolve_device(device: str) -> str:
    """The torch device for a `training.device` or `selfplay.device` setting.

    "auto" is "cuda" where this process sees a GPU (on Ray: where the role was assigned one, as
    Ray hides the others) and "cpu" elsewhere; "cuda" without a visible GPU is an error.
    """
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device = 'cuda', but this process sees no GPU; use 'auto' or 'cpu'")
    return device
