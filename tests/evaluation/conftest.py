"""The run directory of two tiny tic-tac-toe checkpoints that the evaluation tests share."""

from pathlib import Path

import pytest

from tests.evaluation.checkpoints import write_checkpoint


@pytest.fixture
def run_dir(tmp_path) -> Path:
    for i, step in enumerate((100, 200)):
        write_checkpoint(tmp_path / "checkpoints", step, seed=i)
    return tmp_path
