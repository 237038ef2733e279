"""Test-wide settings."""

import pytest
import torch

from games import registry

# One intra-op thread per test process, as every training process uses (muzero.runtime): with
# torch's default of one thread per core, two xdist workers on a 2-core machine oversubscribe it,
# and a small network's LayerNorm took 11 ms a call instead of microseconds.
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _keep_denormals():
    """Undo the denormal flushing that in-process training turns on (muzero.runtime).

    The setting is process-wide, and hypothesis refuses to draw floats in a process that flushes
    denormals, so a training test would otherwise break whichever float property test the xdist
    worker runs after it.
    """
    yield
    torch.set_flush_denormal(False)


@pytest.fixture
def restored_registry():
    """Whatever a test registers is gone after it."""
    before = dict(registry._BOARD_GAMES)
    yield
    registry._BOARD_GAMES.clear()
    registry._BOARD_GAMES.update(before)
