"""Per-process torch settings: the device a `training.device` or `selfplay.device` names."""

import pytest
import torch

from muzero.config import ConfigError
from muzero.runtime import resolve_device


def test_devices_resolve_to_what_this_process_sees():
    gpu = torch.cuda.is_available()
    assert resolve_device("cpu") == "cpu"
    assert resolve_device("auto") == ("cuda" if gpu else "cpu")
    if gpu:
        assert resolve_device("cuda") == "cuda"
    else:
        with pytest.raises(ConfigError, match="sees no GPU; use 'auto' or 'cpu'"):
            resolve_device("cuda")
