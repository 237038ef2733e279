"""The run directory the log tools' tests read."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.replay.fixtures import three_games, write_run


@pytest.fixture
def run(tmp_path: Path) -> Path:
    """A run directory with the three games of `three_games` in one segment."""
    return write_run(tmp_path / "run", three_games())
