"""What the log tools' tests share: a text stream that keeps its text, the command's errors."""

from __future__ import annotations

from datetime import datetime

import pytest

from muzero.cli import main


class Out:
    """A text stream that keeps what is written (and is not a terminal)."""

    def __init__(self) -> None:
        self.parts: list[str] = []

    def write(self, text: str) -> int:
        self.parts.append(text)
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False

    @property
    def text(self) -> str:
        return "".join(self.parts)


def cli_error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """`muzero replay ARGV` fails with one line; that line without its prefix."""
    assert main(["replay", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("muzero: error: "), err
    return err.strip().removeprefix("muzero: error: ")


def date_text(created: float) -> str:
    """The listing's local date of a unix time."""
    return datetime.fromtimestamp(created).strftime("%Y-%m-%d %H:%M:%S")
