"""Test-wide settings."""

import torch

# One intra-op thread per test process, as every training process uses (muzero.runtime): with
# torch's default of one thread per core, two xdist workers on a 2-core machine oversubscribe it,
# and a small network's LayerNorm took 11 ms a call instead of microseconds.
torch.set_num_threads(1)
